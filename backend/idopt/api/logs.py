"""Structured JSON logs carrying the run id and cycle of the message, and the id of the request
being served, when there are ones."""

from __future__ import annotations

import contextvars
import logging
import re
import sys

from pythonjsonlogger.json import JsonFormatter

#: the run whose worker is logging (set by the worker thread)
current_run: contextvars.ContextVar[int | None] = contextvars.ContextVar("current_run", default=None)
#: the request being served (set by :class:`idopt.api.middleware.RequestId`)
current_request: contextvars.ContextVar[str | None] = contextvars.ContextVar("current_request", default=None)
JSON_FIELDS = "%(asctime)s %(levelname)s %(name)s %(message)s %(run_id)s %(cycle)s %(request_id)s"


class RunContext(logging.Filter):
    """Adds ``run_id`` (from the worker's context), ``request_id`` (from the request's) and
    ``cycle`` (from ``extra``) to every record."""

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, "run_id", None) is None:
            record.run_id = current_run.get()
        if getattr(record, "request_id", None) is None:
            record.request_id = current_request.get()
        if not hasattr(record, "cycle"):
            record.cycle = None
        return True


#: a token in a URL's query (``?token=``, ``&access_token=``): never written to a log
_TOKEN_IN_URL = re.compile(r"((?:^|[?&#])(?:access_)?token=)[^&\s\"']+", re.IGNORECASE)


class RedactTokens(logging.Filter):
    """Replaces tokens in URLs (an access log line of ``/ws/alarms?token=...``) by ``***``."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if "token=" in message.lower():
            record.msg, record.args = _TOKEN_IN_URL.sub(r"\1***", message), None
        return True


def formatter(json_logs: bool = True) -> logging.Formatter:
    if json_logs:
        return JsonFormatter(JSON_FIELDS, rename_fields={"asctime": "time", "levelname": "level"})
    return logging.Formatter("%(asctime)s %(levelname)s %(name)s [run %(run_id)s, request %(request_id)s] %(message)s")


def configure(json_logs: bool = True, level: int = logging.INFO) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(RunContext())
    handler.addFilter(RedactTokens())
    handler.setFormatter(formatter(json_logs))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logging.getLogger(name).handlers[:] = []
        logging.getLogger(name).propagate = True
