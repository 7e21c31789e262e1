"""Fixtures of the service tests: an app on a fresh database, its client, a quick subsea scenario."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from idopt.api import create_app
from idopt.api.config import ServiceSettings

#: a subsea plant that is D2 from cycle 6: every algorithm shuts it down within a few dozen cycles
SUBSEA_QUICK = """
name: subsea_quick
case: subsea
method: paper
cycles: 40
covariance: {estimate: {observations: 60}}
shutdown: {model: D2, consecutive: 5}
maintenance: {cycle: 40}
plant:
  degradation:
    - {cycles: [1, 5], model: H}
    - {cycles: [6, null], model: D2}
"""
CSTR_SHORT = "name: cstr_short\ncase: cstr\nmethod: paper\ncycles: 12\ncovariance: {estimate: {observations: 30}}\n"


def make_settings(tmp_path, **changes) -> ServiceSettings:
    return ServiceSettings(data_dir=tmp_path / "data", log_json=False, default_pace=None, **changes)


class LocalClient(TestClient):
    """A test client that, like a browser on the operator's machine, addresses the service as
    http://127.0.0.1 (TestClient's default host, ``testserver``, is refused without tokens: it is
    not a loopback name)."""

    def __init__(self, app, **kwargs) -> None:
        super().__init__(app, base_url="http://127.0.0.1", **kwargs)

    def websocket_connect(self, url: str, *args, **kwargs):
        if url.startswith("/"):
            url = f"ws://127.0.0.1{url}"
        return super().websocket_connect(url, *args, **kwargs)


@pytest.fixture
def settings(tmp_path) -> ServiceSettings:
    return make_settings(tmp_path)


@pytest.fixture
def client(settings):
    with LocalClient(create_app(settings)) as c:
        yield c


def wait_for(predicate, timeout: float = 60.0, interval: float = 0.05):
    """Poll until ``predicate()`` is truthy; return its value."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout} s")


def upload(client, text: str, **params):
    r = client.post("/api/scenarios", content=text, headers={"content-type": "application/yaml"}, params=params)
    assert r.status_code == 201, r.text
    return r.json()
