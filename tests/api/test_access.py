"""Access control: bearer tokens with roles; no wildcard CORS; health endpoints are open."""

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from idopt.api import create_app
from idopt.api.config import ServiceSettings

from .conftest import CSTR_SHORT, make_settings, receive_json

TOKENS = {"v-token": "viewer", "o-token": "operator", "e-token": "engineer"}


@pytest.fixture
def secured(tmp_path):
    with TestClient(create_app(make_settings(tmp_path, tokens=TOKENS))) as c:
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
    assert secured.get("/api/scenarios", headers=auth("v-token")).status_code == 200
    create = {"scenario": "cstr_paper", "algorithm": "baseline"}
    assert secured.post("/api/runs", json=create, headers=auth("v-token")).status_code == 403
    run = secured.post("/api/runs", json=create, headers=auth("o-token"))
    assert run.status_code == 201
    assert secured.post(f"/api/runs/{run.json()['id']}/stop", headers=auth("v-token")).status_code == 403
    assert secured.post(f"/api/runs/{run.json()['id']}/stop", headers=auth("o-token")).status_code == 200
    upload = {"content": CSTR_SHORT, "headers": {"content-type": "application/yaml"}}
    assert secured.post("/api/scenarios", **{**upload, "headers": {**upload["headers"], **auth("o-token")}}
                        ).status_code == 403
    assert secured.post("/api/scenarios", **{**upload, "headers": {**upload["headers"], **auth("e-token")}}
                        ).status_code == 201
    inline = {"scenario_text": CSTR_SHORT.replace("cstr_short", "inline")}
    assert secured.post("/api/runs", json=inline, headers=auth("o-token")).status_code == 403
    assert secured.post("/api/runs", json=inline, headers=auth("e-token")).status_code == 201


def test_websocket_needs_a_token(secured):
    for path in ("/ws/alarms", "/ws/runs/1"):
        with pytest.raises(WebSocketDisconnect) as exc, secured.websocket_connect(path) as ws:
            receive_json(ws, f"the close of {path} without a token")  # accepted, then closed with the code
        assert exc.value.code == 4401
    with secured.websocket_connect("/ws/alarms?token=v-token") as ws:
        assert receive_json(ws, "the hello of a viewer's alarm stream")["type"] == "hello"


def test_wildcard_cors_is_refused():
    with pytest.raises(ValueError, match="wildcard"):
        ServiceSettings(cors_origins=["*"])


def test_cors_only_for_listed_origins(tmp_path):
    settings = make_settings(tmp_path, cors_origins=["http://ops.example"])
    with TestClient(create_app(settings)) as c:
        ok = c.get("/api/runs", headers={"origin": "http://ops.example"})
        assert ok.headers.get("access-control-allow-origin") == "http://ops.example"
        other = c.get("/api/runs", headers={"origin": "http://evil.example"})
        assert "access-control-allow-origin" not in other.headers
