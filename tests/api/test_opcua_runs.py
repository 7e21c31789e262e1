"""Runs of a plant over OPC UA through the service, against a real asyncua plant server in this
process: advisory (the recommendation published to its nodes), supervised (a setpoint written only
after an operator approved it, within the limits, every step audited), and the faults (alarms in
words, inputs held, back-off, and no cycle lost or read twice)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
import yaml
from asyncua import Client, ua

from idopt import Run, parse_scenario
from idopt.api import create_app
from idopt.cases import get_case_class
from idopt.plant.opcua.config import standard_node_map

from ..opcua_helpers import TEST_TIMING, TcpRelay, assert_same_records, endpoint, free_port, plant_server, run_client
from .conftest import CSTR_SHORT, LocalClient, make_settings, receive_json, wait_for

pytestmark = pytest.mark.slow
#: 12 cycles, the covariance estimated (the server publishes its truth: a simulated plant)
SCENARIO = parse_scenario(yaml.safe_load(CSTR_SHORT))
#: named tokens: the audit names the identity of the token, never a name typed in the request
TOKENS = {
    f"{role}-token-0123456789abcdef": {"name": name, "role": role}
    for name, role in (("e.engineer", "engineer"), ("a.operator", "operator"), ("v.viewer", "viewer"))
}
AS = {spec["role"]: {"Authorization": f"Bearer {token}"} for token, spec in TOKENS.items()}
OPERATOR = {"operator": "somebody else", "comment": "within the envelope"}


@pytest.fixture
def client(tmp_path) -> Iterator[LocalClient]:
    with LocalClient(create_app(make_settings(tmp_path, tokens=TOKENS))) as c:
        r = c.post("/api/scenarios", content=CSTR_SHORT, headers={"content-type": "application/yaml", **AS["engineer"]})
        assert r.status_code == 201, r.text
        yield c


#: the case of cstr_short's plant (its node names)
CSTR_CASE = get_case_class("cstr").from_parameters(parse_scenario(yaml.safe_load(CSTR_SHORT)).plant)


def plant(ep: str, mode: str, **changes: Any) -> dict[str, Any]:
    return {"opcua": {"endpoint": ep, "mode": mode, "timing": TEST_TIMING, **changes}}


def create(client: LocalClient, ep: str, mode: str, algorithm: str = "ecm", seed: int = 3, **changes: Any) -> dict:
    r = client.post(
        "/api/runs",
        headers=AS["engineer"],
        json={
            "scenario": "cstr_short",
            "algorithm": algorithm,
            "seed": seed,
            "plant": plant(ep, mode, **changes),
            "start": True,
        },
    )
    assert r.status_code == 201, r.text
    return r.json()


def get(client: LocalClient, path: str, **params: Any) -> Any:
    r = client.get(path, headers=AS["viewer"], params=params)
    assert r.status_code == 200, r.text
    return r.json()


def in_process(algorithm: str, seed: int, cycles: int) -> list[dict]:
    run = Run(SCENARIO, algorithm=algorithm, seed=seed, cycles=cycles)
    run.run()
    return [r.to_json() for r in run.records]


def pending(client: LocalClient, run_id: int, cycle: int, timeout: float = 120) -> dict:
    """The pending approval of ``cycle``'s recommendation, once proposed."""

    def find() -> dict | None:
        rows = get(client, f"/api/runs/{run_id}/approvals", status="pending")
        return rows[0] if rows and rows[0]["cycle"] == cycle else None

    return wait_for(find, timeout)


def cycles(client: LocalClient, run_id: int, n: int, timeout: float = 120) -> list[dict]:
    wait_for(lambda: get(client, f"/api/runs/{run_id}")["cycles"] >= n, timeout)
    return get(client, f"/api/runs/{run_id}/cycles")


def plant_alarms(client: LocalClient, run_id: int, kind: str, active: bool) -> list[dict]:
    return [a for a in get(client, "/api/alarms", run_id=run_id) if a["kind"] == kind and a["active"] is active]


def write_setpoint(ep: str, value: float) -> None:
    """An operator at the DCS types a setpoint (a separate OPC UA client)."""

    async def write() -> None:
        async with Client(ep) as c:
            ns = await c.get_namespace_index("urn:idopt:plant")
            await c.get_node(ua.NodeId("Plant.Setpoints.F1", ns)).write_value(
                ua.DataValue(ua.Variant(value, ua.VariantType.Double))
            )

    run_client(write)


def test_advisory_publishes_each_recommendation_and_writes_no_setpoint(client):
    """The run writes only the recommendation nodes; an operator copying each recommendation to
    the setpoint makes the in-process run (to 1e-9)."""
    with plant_server(SCENARIO, seed=3) as server:
        srv, ep = server.server, server.server.endpoint
        run = create(client, ep, "advisory")
        for k in range(1, 12):
            server.call(
                lambda k=k: srv.wait_for(f"recommendation {k}", lambda: srv.value("Recommendation", "Cycle") == k, 60)
            )
            assert srv.writes == k - 1  # the run itself never wrote a setpoint
            recommended = srv.value("Recommendation", "F1")
            assert recommended == get(client, f"/api/runs/{run['id']}/cycles", first=k)[0]["u_next"]["F1"]
            write_setpoint(ep, recommended)
        got = cycles(client, run["id"], 12)
        wait_for(lambda: get(client, f"/api/runs/{run['id']}")["status"] == "finished", 60)
        assert srv.value("Recommendation", "Identified") == got[-1]["identified"]
    assert_same_records(got, in_process("ecm", 3, 12))


def test_supervised_writes_only_what_an_operator_approved(client):
    """The approval shows the recommendation beside the current setpoint and what the rate limit
    allows; approved, exactly that is written, with who approved it in the audit trail; rejected,
    nothing is written; a decision the plant outran expires."""
    with plant_server(SCENARIO, seed=3) as server:
        srv = server.server
        run = create(client, srv.endpoint, "supervised", limits={"F1": {"max_step": 0.25}})
        rid = run["id"]
        first = pending(client, rid, 1)
        record = get(client, f"/api/runs/{rid}/cycles")[0]
        assert first["recommended"] == record["u_next"] and first["current"] == {"F1": 8.0}
        assert abs(record["u_next"]["F1"] - 8.0) > 0.25  # the first move is larger than the rate limit allows
        moved = 8.0 + (0.25 if record["u_next"]["F1"] > 8.0 else -0.25)
        assert first["proposed"] == {"F1": moved} and first["limited_by"] == {"F1": "rate limit 0.25 per write"}
        assert srv.writes == 0 and get(client, f"/api/runs/{rid}")["cycles"] == 1  # held until approved

        assert (
            client.post(f"/api/approvals/{first['id']}/approve", json=OPERATOR, headers=AS["viewer"]).status_code == 403
        )
        approved = client.post(f"/api/approvals/{first['id']}/approve", json=OPERATOR, headers=AS["operator"])
        assert approved.status_code == 200 and approved.json()["decided_by"] == "a.operator"
        assert (
            client.post(f"/api/approvals/{first['id']}/reject", json=OPERATOR, headers=AS["operator"]).status_code
            == 409
        )
        second = pending(client, rid, 2)
        assert srv.writes == 1 and srv.history[1].u[0] == moved
        assert get(client, f"/api/runs/{rid}/cycles")[1]["u_applied"] == {"F1": moved}
        assert get(client, f"/api/approvals/{first['id']}")["written"] == {"F1": moved}

        no_comment = client.post(
            f"/api/approvals/{second['id']}/reject", json={"operator": "B"}, headers=AS["operator"]
        )
        assert no_comment.status_code == 422 and "comment" in no_comment.text
        rejected = client.post(
            f"/api/approvals/{second['id']}/reject",
            headers=AS["operator"],
            json={"operator": "B. Operator", "comment": "hold for the lab sample"},
        )
        assert rejected.status_code == 200 and rejected.json()["status"] == "rejected"
        server.call(srv.advance)  # the plant reaches its next steady state at the held setpoint
        third = pending(client, rid, 3)
        assert srv.writes == 1 and get(client, f"/api/runs/{rid}/cycles")[2]["u_applied"] == {"F1": moved}
        assert third["current"] == {"F1": moved}
        server.call(srv.advance)  # and again, before anyone decided
        cycles(client, rid, 4)
        wait_for(lambda: get(client, f"/api/approvals/{third['id']}")["status"] == "expired", 60)
        assert (
            client.post(f"/api/approvals/{third['id']}/approve", json=OPERATOR, headers=AS["operator"]).status_code
            == 409
        )
        fourth = pending(client, rid, 4)
        assert client.post(f"/api/runs/{rid}/stop", headers=AS["operator"]).status_code == 200
        wait_for(lambda: get(client, f"/api/approvals/{fourth['id']}")["status"] == "expired", 60)
        assert srv.writes == 1

    trail = get(client, "/api/approvals/audit", run_id=rid)
    assert [(e["cycle"], e["action"], e["actor"]) for e in trail] == [
        (1, "proposed", "engine"),
        (1, "approved", "a.operator"),
        (1, "written", "engine"),
        (2, "proposed", "engine"),
        (2, "rejected", "a.operator"),
        (3, "proposed", "engine"),
        (3, "expired", "engine"),
        (4, "proposed", "engine"),
        (4, "expired", "engine"),
    ]
    assert trail[1]["role"] == "operator" and trail[2]["values"] == {"written": {"F1": moved}, "before": {"F1": 8.0}}
    assert trail[2]["comment"] == "approved by a.operator (operator)"
    assert trail[4]["comment"] == "hold for the lab sample"
    with client.websocket_connect(f"/ws/runs/{rid}?resume_from=0", headers=AS["viewer"]) as ws:
        assert receive_json(ws, "the hello")["type"] == "hello"
        kinds = [
            receive_json(ws, f"message {n} of the backlog")["type"]
            for n in range(get(client, f"/api/runs/{rid}")["last_seq"])
        ]
    assert kinds.count("approval") == len(trail)


def test_supervised_approving_every_change_is_the_in_process_run(client):
    with plant_server(SCENARIO, seed=5) as server:
        run = create(client, server.server.endpoint, "supervised", algorithm="baseline", seed=5)
        for k in range(1, 12):
            a = pending(client, run["id"], k)
            assert a["proposed"] == a["recommended"] and not a["limited_by"]
            assert (
                client.post(f"/api/approvals/{a['id']}/approve", json=OPERATOR, headers=AS["operator"]).status_code
                == 200
            )
        got = cycles(client, run["id"], 12)
    assert_same_records(got, in_process("baseline", 5, 12))


def test_connection_lost_alarm_back_off_and_no_cycle_lost(client):
    """The cable is cut while an approval waits: the approved write fails (audited), an alarm says
    so, the inputs are held; once the link is back the alarm returns to normal, the change is
    proposed again, and the run goes on as the in-process run."""
    with plant_server(SCENARIO, seed=7) as server, TcpRelay(server.server.port) as relay:
        run = create(client, endpoint(relay.port), "supervised", algorithm="baseline", seed=7)
        rid = run["id"]
        for k in (1, 2):
            a = pending(client, rid, k)
            client.post(f"/api/approvals/{a['id']}/approve", json=OPERATOR, headers=AS["operator"])
        waiting = pending(client, rid, 3)
        relay.cut()
        client.post(f"/api/approvals/{waiting['id']}/approve", json=OPERATOR, headers=AS["operator"])
        wait_for(lambda: get(client, f"/api/approvals/{waiting['id']}")["status"] == "failed", 60)
        alarm = wait_for(lambda: plant_alarms(client, rid, "plant_connection", True), 60)[0]
        assert alarm["source"] == "connection" and "inputs held; reconnecting with back-off" in alarm["message"]
        assert relay.port and str(relay.port) in alarm["message"]
        assert server.server.writes == 2 and get(client, f"/api/runs/{rid}")["cycles"] == 3
        assert get(client, f"/api/runs/{rid}")["status"] == "running"
        relay.restore()
        wait_for(lambda: plant_alarms(client, rid, "plant_connection", False), 60)
        for k in range(3, 12):
            a = pending(client, rid, k)
            client.post(f"/api/approvals/{a['id']}/approve", json=OPERATOR, headers=AS["operator"])
        got = cycles(client, rid, 12)
        assert server.server.counter == 12 and server.server.writes == 11
    assert_same_records(got, in_process("baseline", 7, 12))
    actions = [(e["cycle"], e["action"]) for e in get(client, "/api/approvals/audit", run_id=rid) if e["cycle"] == 3]
    assert actions == [
        (3, "proposed"),
        (3, "approved"),
        (3, "write_failed"),
        (3, "proposed"),
        (3, "approved"),
        (3, "written"),
    ]
    assert not plant_alarms(client, rid, "plant_connection", True)


def test_data_not_usable_alarm_and_the_plants_next_cycle(client):
    """A Bad value at the plant's cycle 3: an alarm names it, that cycle is not used, the run's
    cycle 3 is the plant's cycle 4, and the alarm returns to normal with it."""
    with plant_server(SCENARIO, seed=2) as server:
        srv = server.server
        srv.faults[(3, "Plant.Outputs.Cb")] = "bad"
        run = create(client, srv.endpoint, "supervised", algorithm="baseline", seed=2)
        rid = run["id"]
        for k in (1, 2):
            a = pending(client, rid, k)
            client.post(f"/api/approvals/{a['id']}/approve", json=OPERATOR, headers=AS["operator"])
        alarm = wait_for(lambda: plant_alarms(client, rid, "plant_data", True), 60)[0]
        assert alarm["source"] == "outputs.Cb" and alarm["priority"] == "medium"
        assert "is BadSensorFailure at cycle 3; that cycle's data are not used; inputs held" in alarm["message"]
        assert get(client, f"/api/runs/{rid}")["cycles"] == 2
        server.call(srv.advance)
        got = cycles(client, rid, 3)
        wait_for(lambda: plant_alarms(client, rid, "plant_data", False), 60)
        history = {c.counter: c for c in srv.history}
    assert got[2]["y_measured"]["Cb"] == history[4].reading.observation.y[0]
    # the plant's cycles 3 and 4 both ran at the change approved at cycle 2: the input was held
    assert got[2]["u_applied"] == {"F1": history[3].u[0]} == {"F1": history[4].u[0]} == got[1]["u_next"]


def test_a_server_that_is_down_or_misconfigured_is_an_alarm_not_a_failure(client):
    ep = endpoint(free_port())
    run = create(client, ep, "supervised")
    alarm = wait_for(lambda: plant_alarms(client, run["id"], "plant_connection", True), 60)[0]
    assert f"cannot connect to {ep}" in alarm["message"]
    assert get(client, f"/api/runs/{run['id']}")["status"] == "running"
    with plant_server(SCENARIO, seed=3, endpoint=ep):
        pending(client, run["id"], 1)
        wait_for(lambda: plant_alarms(client, run["id"], "plant_connection", False), 60)
    nodes = {
        "cycle": "nsu=urn:idopt:plant;s=Plant.CycleCounter",
        "inputs": {"F1": {"setpoint": "nsu=urn:idopt:plant;s=Plant.Setpoints.F1"}},
        "outputs": {
            "Cb": "nsu=urn:idopt:plant;s=Plant.Outputs.Cb",
            "Cc": "nsu=urn:idopt:plant;s=Plant.Outputs.Cc",
            "Cd": "nsu=urn:idopt:plant;s=Plant.Outputs.Nope",
        },
        "gradient": {o: {"F1": f"nsu=urn:idopt:plant;s=Plant.Gradient.{o}.F1"} for o in ("Cb", "Cc", "Cd")},
        "truth": "nsu=urn:idopt:plant;s=Plant.Simulation.Truth",
    }
    with plant_server(SCENARIO, seed=3) as server:
        broken = create(client, server.server.endpoint, "advisory", nodes=nodes)
        alarm = wait_for(lambda: plant_alarms(client, broken["id"], "plant_configuration", True), 60)[0]
    assert alarm["priority"] == "high" and alarm["source"] == "outputs.Cd"
    assert "node nsu=urn:idopt:plant;s=Plant.Outputs.Nope (outputs.Cd) does not exist on the server" in alarm["message"]
    assert get(client, f"/api/runs/{broken['id']}")["cycles"] == 0


@pytest.mark.parametrize(
    ("change", "status", "text"),
    [
        ({"limits": {"F9": {"max_step": 1}}}, 422, '"loc":["body","plant","opcua","limits","F9"]'),
        (
            {"nodes": {"cycle": "i=1", "inputs": {}, "outputs": {}, "gradient": {}}},
            422,
            '"loc":["body","plant","opcua","nodes","inputs","F1"],"msg":"missing"',
        ),
        (
            {"nodes": {"cycle": "not a node id", "inputs": {}, "outputs": {}, "gradient": {}}},
            422,
            "is not an OPC UA node id",
        ),
        ({"timing": {"cycle_timeout": -1}}, 422, '"loc":["body","plant","opcua","timing","cycle_timeout"]'),
        (
            {
                "security": {
                    "certificate": "c.der",
                    "private_key": "k.pem",
                    "server_certificate": "s.der",
                    "username": "rto",
                    "password_env": "IDOPT_NOT_SET_ANYWHERE",
                }
            },
            422,
            "the environment variable IDOPT_NOT_SET_ANYWHERE is not set",
        ),
        (
            {"security": {"certificate": "c.der", "private_key": "k.pem", "server_certificate": "s.der"}},
            422,
            '"loc":["body","plant","opcua","security","certificate"],"msg":"must lie inside the service\'s certificate '
            "folder",
        ),
        (
            {"security": {"certificate": "/etc/passwd", "private_key": "k.pem", "server_certificate": "s.der"}},
            422,
            '"loc":["body","plant","opcua","security","certificate"],"msg":"must lie inside',
        ),
        (
            {
                "nodes": {
                    **standard_node_map(CSTR_CASE).model_dump(),
                    "gradient": None,
                    "probes": {"F1": {"plus": {"Cb": "i=1"}, "minus": {"Cb": "i=2"}, "step": 50.0}},
                }
            },
            422,
            '"loc":["body","plant","opcua","nodes","probes","F1","step"],"msg":"at most half the input\'s range',
        ),
    ],
)
def test_a_bad_plant_connection_is_refused_by_field(client, change, status, text):
    r = client.post(
        "/api/runs",
        headers=AS["engineer"],
        json={"scenario": "cstr_short", "plant": plant("opc.tcp://127.0.0.1:1/x", "advisory", **change)},
    )
    assert r.status_code == status, r.text
    assert text in r.text
    assert get(client, "/api/runs") == []


def test_who_may_connect_a_run_to_a_plant(client):
    body = {"scenario": "cstr_short", "plant": plant("opc.tcp://127.0.0.1:1/x", "supervised")}
    assert client.post("/api/runs", headers=AS["operator"], json=body).status_code == 403
    both = client.post("/api/runs", headers=AS["engineer"], json={**body, "advisory": True})
    assert both.status_code == 422 and '"loc":["body","advisory"]' in both.text
    real = {
        **body,
        "plant": plant(
            "opc.tcp://127.0.0.1:1/x",
            "advisory",
            nodes={
                "cycle": "i=1",
                "inputs": {"F1": {"setpoint": "i=2"}},
                "outputs": {"Cb": "i=3", "Cc": "i=4", "Cd": "i=5"},
                "gradient": {o: {"F1": "i=6"} for o in ("Cb", "Cc", "Cd")},
            },
        ),
    }
    needs_cov = client.post("/api/runs", headers=AS["engineer"], json=real)  # no truth: a real plant
    assert needs_cov.status_code == 422 and "a run of a real plant needs a covariance file" in needs_cov.text


def test_serve_with_the_simulated_plant_server_beside_it(tmp_path):
    """``idopt serve --plant-server``: the service says where its plant is and what to POST."""
    ep = endpoint(free_port())
    settings = make_settings(
        tmp_path, plant_server="cstr_paper", plant_server_endpoint=ep, plant_server_settle=0.0, plant_server_period=None
    )
    with LocalClient(create_app(settings)) as c:
        facts = c.get("/api/plant-server").json()
        assert facts["endpoint"] == ep and facts["scenario"] == "cstr_paper" and facts["cycle"] == 1
        run = c.post("/api/runs", json={"scenario": "cstr_paper", "plant": facts["plant"], "start": True}).json()
        first = wait_for(lambda: next(iter(c.get(f"/api/runs/{run['id']}/approvals").json()), None), 120)
        assert first["status"] == "pending" and first["current"] == {"F1": 8.0}
    with LocalClient(create_app(make_settings(tmp_path / "b"))) as c:
        missing = c.get("/api/plant-server")
        assert missing.status_code == 404 and "--plant-server" in missing.text
