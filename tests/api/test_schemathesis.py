"""Property-based bad input for every operation of the OpenAPI schema (the schemathesis CLI),
against a real uvicorn: whatever it sends, no response is a server error."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .server import Server

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1200)]  # the fuzzer itself may take 900 s


def test_no_server_errors_on_any_operation(tmp_path):
    cli = shutil.which("schemathesis") or str(Path(sys.executable).parent / "schemathesis")
    # Runs that the fuzzer creates step slowly, so they do not starve the service of CPU.
    server = Server(tmp_path / "data", env={"IDOPT_DEFAULT_PACE": "1"}).start()
    try:
        done = subprocess.run(
            [
                cli,
                "run",
                f"{server.url}/openapi.json",
                "--checks",
                "not_a_server_error",
                "--max-examples",
                "40",
                "--seed",
                "1",
                "--request-timeout",
                "30",
                "--suppress-health-check",
                "all",
                "--no-color",
            ],
            capture_output=True,
            text=True,
            timeout=900,
            cwd=tmp_path,
        )
    finally:
        server.stop()
    report = done.stdout + done.stderr
    assert done.returncode == 0, report[-6000:]
    assert "passed" in report.lower()
    log = server.log.read_text()
    assert not re.search(r'HTTP/1\.1" 5\d\d', log), "a 5xx in the access log"
    assert "Exception in ASGI application" not in log
