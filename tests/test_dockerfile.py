"""The Dockerfile, without a Docker engine: hadolint, its stages and lock, then the image's exact
start command and health check, run here with the image's environment (its paths mapped into this
checkout). scripts/container-smoke.sh builds and runs the real image with podman (.ci/run runs it)."""

import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import httpx
import pytest
from packaging.requirements import Requirement

from idopt.scenario import reference_dir
from tests.api.server import free_port

from .conftest import REPO

DOCKERFILE = REPO / "Dockerfile"


def instructions() -> list[tuple[str, str]]:
    text = re.sub(r"\\\n\s*", " ", DOCKERFILE.read_text())
    return [
        (line.split(None, 1)[0].upper(), line.split(None, 1)[1])
        for line in text.splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]


def stages() -> list[list[tuple[str, str]]]:
    """The instructions of each build stage, in order (the last is the image)."""
    out: list[list[tuple[str, str]]] = []
    for op, rest in instructions():
        if op == "FROM":
            out.append([])
        if out:
            out[-1].append((op, rest))
    return out


def image_env() -> dict[str, str]:
    """The image's ENV, but PATH (it extends the base image's, which is not this machine's)."""
    env = {}
    for op, rest in stages()[-1]:
        if op == "ENV":
            env.update(dict(re.findall(r"(\w+)=(\S+)", rest)))
    env.pop("PATH", None)
    return env


def exec_form(op: str) -> list[str]:
    rest = next(r for o, r in instructions() if o == op)
    if op == "HEALTHCHECK":
        rest = rest.split("CMD", 1)[1]
    return json.loads(rest)


def bin_path(name: str) -> str:
    return shutil.which(name) or str(Path(sys.executable).parent / name)


def test_hadolint_is_clean():
    done = subprocess.run([bin_path("hadolint"), str(DOCKERFILE)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_image_runs_as_non_root_with_a_healthcheck():
    ops = dict(stages()[-1])
    assert ops["USER"].split(":")[0] not in ("0", "root")
    assert "HEALTHCHECK" in ops and exec_form("CMD")[:2] == ["idopt", "serve"]


def test_every_stage_builds_on_the_base_image_argument():
    """`docker build .` gets python:3.11-slim; podman without a registry swaps every stage's base."""
    assert instructions()[0] == ("ARG", "BASE_IMAGE=python:3.11-slim")
    bases = [rest.split()[0] for op, rest in instructions() if op == "FROM"]
    assert len(bases) >= 2 and set(bases) == {"${BASE_IMAGE}"}


def test_the_image_installs_the_lock_by_hash_and_keeps_no_build_tools():
    build, final = stages()[0], stages()[-1]
    installs = " ".join(rest for op, rest in build if op == "RUN")
    assert "--require-hashes --no-deps -r requirements.lock" in " ".join(installs.split())
    assert "--no-build-isolation" in installs  # the build backend too comes from its lock, by hash
    image = " ".join(f"{op} {rest}" for op, rest in final)
    assert not re.search(r"apt-get|pip |gcc|setuptools|requirements", image), image
    assert [rest for op, rest in final if op == "COPY" and "--from" in rest] == ["--from=build /opt/idopt /opt/idopt"]


def test_the_lock_pins_every_dependency_of_pyproject():
    """Offline half of `scripts/lock.sh --check` (CI runs the whole, which resolves again): each
    dependency of the image is pinned at a version it allows, with hashes."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    wanted = [*project["project"]["dependencies"], *project["project"]["optional-dependencies"]["postgres"]]
    for lock, requirements in (
        ("requirements.lock", wanted),
        ("requirements-build.lock", project["build-system"]["requires"]),
    ):
        text = (REPO / lock).read_text()
        pins = dict(re.findall(r"^([A-Za-z0-9._-]+)==(\S+) \\$", text, re.MULTILINE))
        pins = {re.sub(r"[-_.]+", "-", name).lower(): version for name, version in pins.items()}
        assert pins and text.count("--hash=sha256:") >= len(pins)
        for line in requirements:
            req = Requirement(line)
            name = re.sub(r"[-_.]+", "-", req.name).lower()
            assert name in pins, f"{name} is not in {lock}: run scripts/lock.sh"
            assert req.specifier.contains(pins[name]), f"{lock} has {name}=={pins[name]}, not {req}: scripts/lock.sh"


@pytest.mark.slow
def test_the_exact_start_command_serves_and_passes_its_healthcheck(tmp_path):
    env = {**os.environ, **image_env()}
    # The image's paths, mapped into this checkout; the port is the image's variable.
    env.update(
        IDOPT_DATA_DIR=str(tmp_path / "data"),
        IDOPT_SCENARIOS_DIR=str(REPO / "scenarios"),
        IDOPT_FRONTEND_DIR=str(REPO / "frontend"),
        IDOPT_REFERENCE_DIR=str(reference_dir()),
        IDOPT_PORT=str(free_port()),
    )
    env.pop("IDOPT_TOKENS", None)
    cmd = exec_form("CMD")
    cmd[0] = bin_path(cmd[0])
    log = tmp_path / "serve.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, cwd=tmp_path)
    try:
        health = exec_form("HEALTHCHECK")
        health[0] = sys.executable if health[0] == "python" else health[0]
        deadline = time.monotonic() + 120
        while subprocess.run(health, env=env, capture_output=True, timeout=60).returncode != 0:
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
