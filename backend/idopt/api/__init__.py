"""The operator service: FastAPI routes over the engine, persistence, streaming and alarms."""

from idopt.api.main import create_app, serve

__all__ = ["create_app", "serve"]
