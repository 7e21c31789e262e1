"""The FastAPI application and ``idopt serve``."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import sys
from collections.abc import AsyncIterator

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from idopt import __version__
from idopt.api import http_errors, logs, storage, wsproto
from idopt.api.config import Role, ServiceSettings
from idopt.api.db import Database
from idopt.api.limits import BodyLimits
from idopt.api.middleware import RequestId
from idopt.api.query import reject_unknown_query
from idopt.api.routes import alarms, approvals, console, frontend, groups, health, plant_server, runs, scenarios, ws
from idopt.api.security import RequestGuard, SecurityHeaders, is_loopback
from idopt.api.services.alarms import AlarmService
from idopt.api.services.approvals import ApprovalService
from idopt.api.services.plant_link import PlantLinks
from idopt.api.services.plant_server import start_plant_server
from idopt.api.services.processes import ProcessPool
from idopt.api.services.repository import RunRepository
from idopt.api.services.run_locks import RunLocks
from idopt.api.services.runs import RunService
from idopt.api.services.scenarios import ScenarioService
from idopt.api.services.stream import Broadcaster
from idopt.api.services.tokens import TokenService
from idopt.api.services.worker import ThreadWorker, WorkerFactory
from idopt.errors import IdoptError
from idopt.settings import REPO_ROOT, get_settings

log = logging.getLogger("idopt.api")
REPO_FRONTEND = REPO_ROOT / "frontend"
DESCRIPTION = """Operator service of **idopt**: modifier adaptation over candidate models with a Bayesian
belief. Create runs from scenarios (or comparison groups of the three algorithms), control them,
stream their cycles over `/ws/runs/{id}`, and manage their alarms (ISA-18.2 life cycle).
With tokens configured (`idopt token create NAME --role operator`), send `Authorization: Bearer <token>`;
a websocket sends `{"type": "auth", "token": "<token>"}` as its first message."""


def create_app(settings: ServiceSettings | None = None, lock: storage.WriterLock | None = None) -> FastAPI:
    """The service. ``lock``: the writer lock of its database when the caller took it already
    (``idopt serve`` does, to refuse a held data directory before anything starts)."""
    settings = settings or get_settings(ServiceSettings)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        held = lock or storage.prepare(settings.url, settings.data_dir, settings.database_url is None)
        try:
            db = Database(settings.url)  # migrates the database to the newest schema first
        except BaseException:
            if held is not None:
                held.release(clean=held.previous.clean if held.previous else True)
            raise
        broadcaster = Broadcaster(asyncio.get_running_loop(), settings.websocket_queue)
        pool = (
            ProcessPool(settings.worker_processes or 1, settings.log_json, settings.worker_niceness)
            if settings.workers == "process"
            else None
        )
        factory: WorkerFactory = pool.factory if pool is not None else ThreadWorker
        app.state.db = db
        app.state.health = storage.StorageHealth()
        app.state.broadcaster = broadcaster
        app.state.tokens = TokenService(db, settings)
        app.state.scenarios = ScenarioService(db, settings)
        app.state.alarms = AlarmService(db, broadcaster)
        app.state.pool = pool
        repo = RunRepository(db)
        app.state.runs = RunService(
            repo, broadcaster, app.state.scenarios, settings, factory, RunLocks(settings.database_url), app.state.health
        )
        app.state.approvals = ApprovalService(db, broadcaster)
        # runs of a plant over OPC UA step on a thread of this process (their session lives here)
        app.state.runs.plant_worker_factory = PlantLinks(repo, broadcaster, app.state.approvals).worker
        app.state.runs.recover(held.previous if held is not None else None)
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
            if pool is not None:
                await asyncio.to_thread(pool.close)
            if simulated is not None:
                await asyncio.to_thread(simulated.stop)
            db.dispose()
            if held is not None:
                held.release(clean=True)

    # The docs pages are routes of routes/frontend.py (their scripts served from local files).
    app = FastAPI(
        title="idopt",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
        dependencies=[Depends(reject_unknown_query)],
    )
    app.state.settings = settings
    app.state.frontend_dir = settings.frontend_dir or REPO_FRONTEND

    def tokens_configured() -> bool:
        tokens = getattr(app.state, "tokens", None)
        return bool(settings.tokens) or (tokens is not None and tokens.configured())

    # Innermost first: body limits, request ids, CORS, the Host/Origin guard, the security headers.
    app.add_middleware(BodyLimits, max_bytes=settings.max_body_bytes)
    app.add_middleware(RequestId)
    if settings.cors_origins:  # outside the request ids, so that a 500 carries the CORS headers too
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_credentials=False,
            allow_methods=["GET", "POST", "PATCH"],
            allow_headers=["Authorization", "Content-Type"],
            expose_headers=["X-Request-ID", "Link"],
        )
    app.add_middleware(
        RequestGuard,
        trust_any_host=tokens_configured,
        allowed_hosts=settings.allowed_hosts,
        allowed_origins=settings.cors_origins,
    )
    app.add_middleware(SecurityHeaders)
    http_errors.install(app)
    for router in (
        health.router,
        scenarios.router,
        runs.router,
        groups.router,
        alarms.router,
        console.router,
        approvals.router,
        plant_server.router,
        ws.router,
        frontend.router,
    ):
        app.include_router(router)
    return app


BOOTSTRAP_FILE = "bootstrap-token"


def _bootstrap_token(settings: ServiceSettings, tokens: TokenService, host: str, port: int) -> None:
    """Listening beyond loopback with no token anywhere: make an engineer token named
    ``bootstrap`` and write its URL to a file only this user can read (never to the log)."""
    names = {t.name for t in tokens.list()}
    name = next(n for n in ("bootstrap", *(f"bootstrap-{i}" for i in range(2, 10_000))) if n not in names)
    token = tokens.create(name, Role.engineer)
    # the data directory also with PostgreSQL: the one folder the service may write (the image's /data)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    path = (settings.data_dir / BOOTSTRAP_FILE).resolve()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(f"http://<this host>:{port}/#token={token}\n")
    log.warning(
        "no tokens configured and listening on %s: made the engineer token %r; its URL is in %s "
        "(readable by this user only). Make named tokens with `idopt token create NAME --role ROLE`, "
        "then `idopt token revoke %s`",
        host,
        name,
        path,
        name,
    )


def _prepare(settings: ServiceSettings, host: str, port: int) -> storage.WriterLock | None:
    """Everything that can keep the service from starting, checked before it starts: the data
    directory, the writer lock, the database file and its migrations; the bootstrap token."""
    lock = storage.prepare(settings.url, settings.data_dir, settings.database_url is None)
    try:
        db = Database(settings.url)
        try:
            tokens = TokenService(db, settings)
            if not tokens.configured():
                if is_loopback(host):
                    log.warning(
                        "no tokens: answering requests to %s from this machine only (loopback Host, own "
                        "Origin); `idopt token create NAME --role ROLE` makes named tokens",
                        host,
                    )
                else:
                    _bootstrap_token(settings, tokens, host, port)
        finally:
            db.dispose()
    except BaseException:
        if lock is not None:
            lock.release(clean=lock.previous.clean if lock.previous else True)
        raise
    return lock


def serve(host: str | None = None, port: int | None = None) -> int:
    """Run the service with uvicorn. Without tokens it answers loopback requests only; asked to
    listen elsewhere without tokens, it makes one engineer token (its URL goes to a file)."""
    import uvicorn

    try:
        settings = get_settings(ServiceSettings)
    except ValueError as exc:
        print(f"idopt serve: bad settings: {exc}", file=sys.stderr)
        return 2
    logs.configure(settings.log_json)
    host = host or settings.host
    port = port or settings.port
    try:
        lock = _prepare(settings, host, port)
    except (IdoptError, OSError) as exc:
        print(f"idopt serve: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # the database refuses (read-only file, server unreachable): one line, no trace
        print(f"idopt serve: cannot open the database {settings.url}: {storage.fault_text(exc)}", file=sys.stderr)
        return 1
    try:
        ws = wsproto.protocol(
            settings.websocket_send_timeout, settings.websocket_send_buffer, settings.websocket_close_grace
        )
        uvicorn.run(
            create_app(settings, lock),
            host=host,
            port=port,
            log_config=None,
            server_header=False,
            ws=ws,
            ws_max_size=64 * 1024,
        )
    finally:
        if lock is not None:
            lock.release(clean=True)
    return 0
