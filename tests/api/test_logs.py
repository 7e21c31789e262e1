"""Structured JSON logs carry the run id (from the worker's context) and the cycle."""

import io
import json
import logging
import threading

from pythonjsonlogger.json import JsonFormatter

from idopt.api.logs import RunContext, current_run


def test_log_lines_are_json_with_run_and_cycle():
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    handler.addFilter(RunContext())
    handler.setFormatter(JsonFormatter("%(levelname)s %(name)s %(message)s %(run_id)s %(cycle)s"))
    log = logging.getLogger("idopt.test.logs")
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:

        def worker():
            current_run.set(7)
            log.info("cycle %d done", 12, extra={"cycle": 12})

        thread = threading.Thread(target=worker)
        thread.start()
        thread.join(30)
        assert not thread.is_alive()
        log.info("outside any run")
    finally:
        log.removeHandler(handler)
    first, second = (json.loads(line) for line in stream.getvalue().splitlines())
    assert (first["run_id"], first["cycle"], first["message"]) == (7, 12, "cycle 12 done")
    assert second["run_id"] is None and second["cycle"] is None
