# The idopt demo: the operator service with its page, on the embedded SQLite database.
#   docker build -t idopt .
#   docker run --rm -p 8000:8000 -v idopt-data:/data idopt
# With no IDOPT_TOKENS the service makes one engineer token and logs the URL that carries it.
# -e IDOPT_PLANT_SERVER=cstr_paper also serves that scenario's simulated plant over OPC UA inside the
# container (opc.tcp://127.0.0.1:4840/idopt/; GET /api/plant-server says how to run against it).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    IDOPT_DATA_DIR=/data \
    IDOPT_PORT=8000 \
    IDOPT_SCENARIOS_DIR=/app/scenarios \
    IDOPT_FRONTEND_DIR=/app/frontend

WORKDIR /app
RUN groupadd --system --gid 10001 idopt \
    && useradd --system --uid 10001 --gid idopt --home-dir /app --no-create-home idopt

COPY pyproject.toml README.md ./
COPY backend ./backend
RUN pip install --no-cache-dir .
COPY scenarios ./scenarios
COPY frontend ./frontend
RUN mkdir -p /data && chown 10001:10001 /data

USER 10001:10001
EXPOSE 8000 4840
VOLUME ["/data"]
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f\"http://127.0.0.1:{os.environ['IDOPT_PORT']}/healthz\", timeout=4)"]
CMD ["idopt", "serve", "--host", "0.0.0.0"]
