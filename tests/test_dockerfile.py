"""The Dockerfile, without a Docker engine: hadolint, then the image's exact start command and
health check, run here with the image's environment (its paths mapped into this checkout)."""

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.api.server import free_port

from .conftest import REPO

DOCKERFILE = REPO / "Dockerfile"


def instructions() -> list[tuple[str, str]]:
    text = re.sub(r"\\\n\s*", " ", DOCKERFILE.read_text())
    return [(line.split(None, 1)[0].upper(), line.split(None, 1)[1]) for line in text.splitlines()
            if line.strip() and not line.lstrip().startswith("#")]


def image_env() -> dict[str, str]:
    env = {}
    for op, rest in instructions():
        if op == "ENV":
            env.update(dict(re.findall(r"(\w+)=(\S+)", rest)))
    return env


def exec_form(op: str) -> list[str]:
    rest = next(r for o, r in instructions() if o == op)
    if op == "HEALTHCHECK":
        rest = rest.split("CMD", 1)[1]
    return json.loads(rest)


def bin_path(name: str) -> str:
    return shutil.which(name) or str(Path(sys.executable).parent / name)


def test_hadolint_is_clean():
    done = subprocess.run([bin_path("hadolint"), str(DOCKERFILE)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_image_runs_as_non_root_with_a_healthcheck():
    ops = dict(instructions())
    assert ops["FROM"].startswith("python:3.11-slim")
    assert ops["USER"].split(":")[0] not in ("0", "root")
    assert "HEALTHCHECK" in ops and exec_form("CMD")[:2] == ["idopt", "serve"]


@pytest.mark.slow
def test_the_exact_start_command_serves_and_passes_its_healthcheck(tmp_path):
    env = {**os.environ, **image_env()}
    # The image's paths, mapped into this checkout; the port is the image's variable.
    env.update(IDOPT_DATA_DIR=str(tmp_path / "data"), IDOPT_SCENARIOS_DIR=str(REPO / "scenarios"),
               IDOPT_FRONTEND_DIR=str(REPO / "frontend"), IDOPT_PORT=str(free_port()))
    env.pop("IDOPT_TOKENS", None)
    cmd = exec_form("CMD")
    cmd[0] = bin_path(cmd[0])
    log = tmp_path / "serve.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, cwd=tmp_path)
    try:
        health = exec_form("HEALTHCHECK")
        health[0] = sys.executable if health[0] == "python" else health[0]
        deadline = time.monotonic() + 60
        while subprocess.run(health, env=env, capture_output=True).returncode != 0:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "health check never passed: " + log.read_text()
            time.sleep(0.3)
        # Listening beyond loopback without configured tokens: it made one and wrote its URL to a
        # file only this user reads (the log says where, never the token).
        url_file = tmp_path / "data" / "bootstrap-token"
        assert url_file.stat().st_mode & 0o077 == 0 and str(url_file) in log.read_text()
        token = re.search(r"#token=([\w-]+)", url_file.read_text()).group(1)
        assert token not in log.read_text()
        base = f"http://127.0.0.1:{env['IDOPT_PORT']}"
        with httpx.Client(base_url=base, timeout=10) as http:
            assert http.get("/api/scenarios").status_code == 401
            scenarios = http.get("/api/scenarios", headers={"authorization": f"Bearer {token}"})
            assert scenarios.status_code == 200 and "subsea_paper" in {s["name"] for s in scenarios.json()}
            assert http.get("/readyz").json()["status"] == "ready"
    finally:
        proc.terminate()
        proc.wait(20)
