"""Access control: bearer tokens with roles; no wildcard CORS; health endpoints are open."""

import pytest
from starlette.websockets import WebSocketDisconnect

from idopt.api import create_app
from idopt.api.config import ServiceSettings

from .conftest import CSTR_SHORT, LocalClient, make_settings, receive_json

TOKENS = {
    "v-token-0123456789abcdef": "viewer",
    "o-token-0123456789abcdef": "operator",
    "e-token-0123456789abcdef": "engineer",
}
VIEWER, OPERATOR, ENGINEER = TOKENS


@pytest.fixture
def secured(tmp_path):
    with LocalClient(create_app(make_settings(tmp_path, tokens=TOKENS))) as c:
        yield c


def auth(token):
    return {"authorization": f"Bearer {token}"}


def test_no_token_is_401_and_health_is_open(secured):
    assert secured.get("/healthz").status_code == 200
    assert secured.get("/readyz").status_code == 200
    r = secured.get("/api/runs")
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert secured.get("/api/runs", headers=auth("wrong")).status_code == 401


def test_roles(secured):
    assert secured.get("/api/scenarios", headers=auth(VIEWER)).status_code == 200
    create = {"scenario": "cstr_paper", "algorithm": "baseline"}
    assert secured.post("/api/runs", json=create, headers=auth(VIEWER)).status_code == 403
    run = secured.post("/api/runs", json=create, headers=auth(OPERATOR))
    assert run.status_code == 201
    assert secured.post(f"/api/runs/{run.json()['id']}/stop", headers=auth(VIEWER)).status_code == 403
    assert secured.post(f"/api/runs/{run.json()['id']}/stop", headers=auth(OPERATOR)).status_code == 200
    upload = {"content": CSTR_SHORT, "headers": {"content-type": "application/yaml"}}
    assert (
        secured.post("/api/scenarios", **{**upload, "headers": {**upload["headers"], **auth(OPERATOR)}}).status_code
        == 403
    )
    assert (
        secured.post("/api/scenarios", **{**upload, "headers": {**upload["headers"], **auth(ENGINEER)}}).status_code
        == 201
    )
    inline = {"scenario_text": CSTR_SHORT.replace("cstr_short", "inline")}
    assert secured.post("/api/runs", json=inline, headers=auth(OPERATOR)).status_code == 403
    assert secured.post("/api/runs", json=inline, headers=auth(ENGINEER)).status_code == 201


def test_websocket_needs_a_token_in_its_first_message(secured):
    for path in ("/ws/alarms", "/ws/runs/1"):
        with pytest.raises(WebSocketDisconnect) as exc, secured.websocket_connect(path) as ws:
            ws.send_json({"type": "auth", "token": "wrong-token-0123456789"})
            receive_json(ws, f"the close of {path} after a wrong token")  # accepted, then closed with the code
        assert exc.value.code == 4401
    with secured.websocket_connect("/ws/alarms") as ws:
        ws.send_json({"type": "auth", "token": VIEWER})
        assert receive_json(ws, "the hello of a viewer's alarm stream")["type"] == "hello"
    with secured.websocket_connect("/ws/alarms", headers=auth(VIEWER)) as ws:  # a program may send the header
        assert receive_json(ws, "the hello of an alarm stream authenticated by its header")["type"] == "hello"


def test_a_token_in_the_url_is_refused(secured):
    """A URL is kept by access logs, proxies and browser history: a token there is refused."""
    with pytest.raises(WebSocketDisconnect) as exc, secured.websocket_connect(f"/ws/alarms?token={VIEWER}") as ws:
        receive_json(ws, "the close of a stream with a token in its URL")
    assert exc.value.code == 4401 and "first message" in exc.value.reason


def test_short_tokens_are_refused():
    with pytest.raises(ValueError, match="at least 20 characters"):
        ServiceSettings(tokens={"x": "engineer"})


def test_wildcard_cors_is_refused():
    with pytest.raises(ValueError, match="wildcard"):
        ServiceSettings(cors_origins=["*"])


def test_cors_only_for_listed_origins(tmp_path):
    settings = make_settings(tmp_path, cors_origins=["http://ops.example"])
    with LocalClient(create_app(settings)) as c:
        ok = c.get("/api/runs", headers={"origin": "http://ops.example"})
        assert ok.headers.get("access-control-allow-origin") == "http://ops.example"
        other = c.get("/api/runs", headers={"origin": "http://evil.example"})
        assert "access-control-allow-origin" not in other.headers
