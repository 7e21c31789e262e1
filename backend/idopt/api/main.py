"""The FastAPI application and ``idopt serve``."""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
import secrets
from collections.abc import AsyncIterator

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from idopt import __version__
from idopt.api import http_errors, logs
from idopt.api.config import Role, ServiceSettings
from idopt.api.db import Database
from idopt.api.middleware import RequestId
from idopt.api.query import reject_unknown_query
from idopt.api.routes import alarms, approvals, console, frontend, groups, health, plant_server, runs, scenarios, ws
from idopt.api.services.alarms import AlarmService
from idopt.api.services.approvals import ApprovalService
from idopt.api.services.plant_link import PlantLinks
from idopt.api.services.plant_server import start_plant_server
from idopt.api.services.repository import RunRepository
from idopt.api.services.runs import RunService
from idopt.api.services.scenarios import ScenarioService
from idopt.api.services.stream import Broadcaster
from idopt.settings import REPO_ROOT, get_settings

log = logging.getLogger("idopt.api")
REPO_FRONTEND = REPO_ROOT / "frontend"
DESCRIPTION = """Operator service of **idopt**: modifier adaptation over candidate models with a Bayesian
belief. Create runs from scenarios (or comparison groups of the three algorithms), control them,
stream their cycles over `/ws/runs/{id}`, and manage their alarms (ISA-18.2 life cycle).
With tokens configured, send `Authorization: Bearer <token>` (websockets: `?token=`)."""


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    settings = settings or get_settings(ServiceSettings)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if settings.database_url is None:
            settings.data_dir.mkdir(parents=True, exist_ok=True)
        db = Database(settings.url)  # migrates the database to the newest schema first
        broadcaster = Broadcaster(asyncio.get_running_loop(), settings.websocket_queue)
        app.state.db = db
        app.state.broadcaster = broadcaster
        app.state.scenarios = ScenarioService(db, settings)
        app.state.alarms = AlarmService(db, broadcaster)
        repo = RunRepository(db)
        app.state.runs = RunService(repo, broadcaster, app.state.scenarios, settings)
        app.state.approvals = ApprovalService(db, broadcaster)
        app.state.runs.plant_worker_factory = PlantLinks(repo, broadcaster, app.state.approvals).worker
        app.state.runs.recover()
        app.state.plant_server = simulated = await asyncio.to_thread(start_plant_server, settings)

        async def expire_shelves() -> None:
            while True:
                await asyncio.sleep(1.0)
                try:
                    await asyncio.to_thread(app.state.alarms.expire)
                except Exception:  # the next tick tries again; the service goes on
                    log.exception("expiring shelved alarms failed")

        task = asyncio.create_task(expire_shelves())
        try:
            yield
        finally:
            task.cancel()
            await asyncio.to_thread(app.state.runs.close)
            if simulated is not None:
                await asyncio.to_thread(simulated.stop)
            db.dispose()

    # The docs pages are routes of routes/frontend.py (their scripts served from local files).
    app = FastAPI(title="idopt", version=__version__, description=DESCRIPTION, lifespan=lifespan, docs_url=None,
                  redoc_url=None, dependencies=[Depends(reject_unknown_query)])
    app.state.settings = settings
    app.state.frontend_dir = settings.frontend_dir or REPO_FRONTEND
    app.add_middleware(RequestId)
    if settings.cors_origins:  # outside the request ids, so that a 500 carries the CORS headers too
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_credentials=False,
                           allow_methods=["GET", "POST", "PATCH"], allow_headers=["Authorization", "Content-Type"],
                           expose_headers=["X-Request-ID"])
    http_errors.install(app)
    for router in (health.router, scenarios.router, runs.router, groups.router, alarms.router, console.router,
                   approvals.router, plant_server.router, ws.router, frontend.router):
        app.include_router(router)
    return app


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def serve(host: str | None = None, port: int | None = None) -> int:
    """Run the service with uvicorn. Without tokens it listens on loopback only; asked to listen
    elsewhere without tokens, it makes one engineer token and prints the URL that carries it."""
    import uvicorn

    settings = get_settings(ServiceSettings)
    logs.configure(settings.log_json)
    host = host or settings.host
    port = port or settings.port
    if not settings.tokens:
        if _loopback(host):
            log.warning("no tokens configured (IDOPT_TOKENS): listening on %s only; every request is allowed", host)
        else:
            token = secrets.token_urlsafe(24)
            settings = settings.model_copy(update={"tokens": {token: Role.engineer}})
            log.warning("no tokens configured and listening on %s: generated an engineer token for this process; "
                        "open http://<this host>:%d/#token=%s", host, port, token)
    uvicorn.run(create_app(settings), host=host, port=port, log_config=None, ws="websockets-sansio")
    return 0
