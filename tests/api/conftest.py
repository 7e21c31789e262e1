"""Fixtures of the service tests: an app on a fresh database, its client, a quick subsea scenario,
and the bounded waits every test uses (nothing here waits without a limit)."""

from __future__ import annotations

import inspect
import json
import time

import anyio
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


#: The longest a test waits for one condition or one websocket message. Generous for a loaded
#: 2-core machine, and below pytest-timeout's per-test ceiling (pyproject.toml), so that a wait
#: that never ends fails by naming what it waited for.
WAIT_SECONDS = 120.0


def wait_for(predicate, timeout: float = WAIT_SECONDS, interval: float = 0.05, what: str | None = None):
    """Poll until ``predicate()`` is truthy; return its value. On timeout the failure names what was
    awaited (``what``, else the predicate's source line) and the last value seen."""
    deadline = time.monotonic() + timeout
    value = None
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    if what is None:
        try:
            what = inspect.getsource(predicate).strip()
        except (OSError, TypeError):
            what = repr(predicate)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what} (last value: {value!r})")


def receive_json(ws, what: str, timeout: float = WAIT_SECONDS):
    """The next JSON message of a TestClient websocket session, within ``timeout`` seconds.

    Starlette's ``receive_json()`` waits for ever. This awaits the same channel in the session's
    event loop under ``anyio.fail_after`` (a cancelled receive loses no message), so a message that
    never comes fails the test naming ``what`` it waited for. A close from the server raises
    ``WebSocketDisconnect``, as ``receive_json()`` does.
    """
    channel = getattr(ws, "_send_rx", None)
    assert channel is not None, "starlette's WebSocketTestSession changed: update tests/api/conftest.receive_json"

    async def next_message():
        with anyio.fail_after(timeout):
            return await channel.receive()

    try:
        message = ws.portal.call(next_message)
    except TimeoutError:
        raise AssertionError(f"no websocket message within {timeout:g} s while waiting for {what}") from None
    ws._raise_on_close(message)
    return json.loads(message["text"])


def upload(client, text: str, **params):
    r = client.post("/api/scenarios", content=text, headers={"content-type": "application/yaml"}, params=params)
    assert r.status_code == 201, r.text
    return r.json()
