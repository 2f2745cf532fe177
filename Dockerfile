# The project image of compose.yaml: the installed package, nothing else.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY common ./common
COPY agents ./agents
COPY coordinator ./coordinator
RUN pip install --no-cache-dir . && rendezvous --help > /dev/null
ENV MPLBACKEND=Agg PYTHONUNBUFFERED=1
CMD ["rendezvous", "--help"]
