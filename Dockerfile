# The project image of compose.yaml: the installed package from the lock, nothing else.
FROM python:3.11-slim
WORKDIR /app
# every dependency at the lock's exact version and hash first (a layer that changes only
# with the lock), then the project itself without resolving anything anew
COPY requirements.lock ./
RUN pip install --no-cache-dir --require-hashes -r requirements.lock
COPY pyproject.toml README.md ./
COPY common ./common
COPY agents ./agents
COPY coordinator ./coordinator
RUN pip install --no-cache-dir --no-deps . && rendezvous --help > /dev/null
ENV MPLBACKEND=Agg PYTHONUNBUFFERED=1
CMD ["rendezvous", "--help"]
