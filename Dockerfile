# The project image of compose.yaml: the installed package from the lock, nothing else.
#
# BASE is any image with python3 (3.11) and its venv module: the public Python image
# where a registry is reachable (the default), or one made from Debian's packages where
# none is (`make compose-base`: mmdebstrap, then podman import). Nothing is fetched
# during the build: every dependency comes from the wheelhouse `make wheelhouse` builds
# on the host from the lock (exact versions, hashes checked), so the image is the lock.
ARG BASE=python:3.11-slim
FROM ${BASE}
WORKDIR /app
ENV VIRTUAL_ENV=/opt/rendezvous PATH=/opt/rendezvous/bin:$PATH \
    MPLBACKEND=Agg PYTHONUNBUFFERED=1 PIP_NO_INDEX=1 PIP_DISABLE_PIP_VERSION_CHECK=1
# every dependency at the lock's exact version and hash first (a layer that changes only
# with the lock), then the project's own wheel without resolving anything anew
# Pinocchio links against the OpenMP runtime: present in the local base, added to a
# public one that lacks it (where a registry is reachable, so is its package mirror)
RUN ldconfig -p | grep -q libgomp.so.1 || { apt-get update -q \
    && apt-get install -y -q --no-install-recommends libgomp1 && rm -rf /var/lib/apt/lists/*; }
# (build/wheelhouse/image.lock: requirements.lock without the ros2 extra, same versions)
COPY build/wheelhouse/image.lock ./requirements.lock
RUN --mount=type=bind,source=build/wheelhouse,target=/wheels \
    python3 -m venv "$VIRTUAL_ENV" \
    && pip install -q --find-links /wheels --require-hashes -r requirements.lock
# the project's wheel is copied (so a new build of it is a new layer, never a cached one)
COPY build/wheelhouse/rendezvous-*.whl /tmp/wheel/
RUN pip install -q --no-deps /tmp/wheel/rendezvous-*.whl && rm -rf /tmp/wheel \
    && rendezvous --help > /dev/null
# the kernels: the host's module compiled ahead of time (build/wheelhouse/aot, made by
# `make`), taken when its stamp is this install's (the same sources, numba, numpy and
# Python minor) and it loads here; else numba's compiled now into the installed package's
# cache. Either way an agent started from the image loads them (≈ 0.05 s, ≈ 0.2 s)
# instead of compiling them first (≈ 40 s on 2 cores)
COPY build/wheelhouse/aot/ /tmp/aot/
# (--adopt checks either in a fresh process: the module loads, or numba's cache is filled)
RUN python3 -m common.compiled.aot_build --adopt /tmp/aot && rm -rf /tmp/aot
CMD ["rendezvous", "--help"]
