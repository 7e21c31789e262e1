"""Structured JSON logs carrying the run id and cycle of the message, when there is one."""

from __future__ import annotations

import contextvars
import logging
import sys

from pythonjsonlogger.json import JsonFormatter

#: the run whose worker is logging (set by the worker thread)
current_run: contextvars.ContextVar[int | None] = contextvars.ContextVar("current_run", default=None)


class RunContext(logging.Filter):
    """Adds ``run_id`` (from the worker's context) and ``cycle`` (from ``extra``) to every record."""

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, "run_id", None) is None:
            record.run_id = current_run.get()
        if not hasattr(record, "cycle"):
            record.cycle = None
        return True


def configure(json_logs: bool = True, level: int = logging.INFO) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(RunContext())
    if json_logs:
        handler.setFormatter(JsonFormatter("%(asctime)s %(levelname)s %(name)s %(message)s %(run_id)s %(cycle)s",
                                           rename_fields={"asctime": "time", "levelname": "level"}))
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s [run %(run_id)s] %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logging.getLogger(name).handlers[:] = []
        logging.getLogger(name).propagate = True
