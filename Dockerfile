# The idopt demo: the operator service with its page, on the embedded SQLite database in the /data
# volume, or on an external PostgreSQL through IDOPT_DATABASE_URL.
#   docker build -t idopt .
#   docker run --rm -p 8000:8000 -v idopt-data:/data idopt
# With no IDOPT_TOKENS the service makes one engineer token and logs the URL that carries it.
# -e IDOPT_PLANT_SERVER=cstr_paper also serves that scenario's simulated plant over OPC UA inside the
# container (opc.tcp://127.0.0.1:4840/idopt/; GET /api/plant-server says how to run against it).
# The as_coded scenarios replay recorded runs: mount them with -v .../shared/reference:/reference:ro.
# Every package is installed at the exact version and hash of requirements.lock (scripts/lock.sh).
# BASE_IMAGE swaps the Python base of every stage (scripts/container-smoke.sh builds on a Debian
# bookworm base made with debootstrap, where no registry is reachable).
ARG BASE_IMAGE=python:3.11-slim

# Build stage: the locked dependencies and idopt's own wheel, in a virtualenv copied whole below.
FROM ${BASE_IMAGE} AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
COPY requirements.lock requirements-build.lock ./
RUN python -m venv --without-pip /opt/idopt \
    && python -m venv --without-pip /opt/build \
    && python -m pip --python /opt/idopt/bin/python install --no-cache-dir --require-hashes --no-deps \
        -r requirements.lock \
    && python -m pip --python /opt/build/bin/python install --no-cache-dir --require-hashes --no-deps \
        -r requirements-build.lock
COPY pyproject.toml README.md LICENSE ./
COPY backend ./backend
RUN python -m pip --python /opt/build/bin/python wheel --no-cache-dir --no-deps --no-build-isolation \
        --wheel-dir /wheels . \
    && python -m pip --python /opt/idopt/bin/python install --no-cache-dir --no-deps /wheels/idopt-*.whl

# Final stage: the virtualenv, the scenarios and the page; no build backend, no compiler, no cache.
FROM ${BASE_IMAGE}
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PATH=/opt/idopt/bin:$PATH \
    IDOPT_DATA_DIR=/data \
    IDOPT_PORT=8000 \
    IDOPT_SCENARIOS_DIR=/app/scenarios \
    IDOPT_FRONTEND_DIR=/app/frontend \
    IDOPT_REFERENCE_DIR=/reference

WORKDIR /app
RUN groupadd --system --gid 10001 idopt \
    && useradd --system --uid 10001 --gid idopt --home-dir /app --no-create-home idopt \
    && mkdir -p /data \
    && chown 10001:10001 /data
COPY --from=build /opt/idopt /opt/idopt
COPY scenarios ./scenarios
COPY frontend ./frontend

USER 10001:10001
EXPOSE 8000 4840
VOLUME ["/data"]
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f\"http://127.0.0.1:{os.environ['IDOPT_PORT']}/healthz\", timeout=4)"]
CMD ["idopt", "serve", "--host", "0.0.0.0"]
