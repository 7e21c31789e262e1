"""The OPC UA plant against a real asyncua plant server in this process (no protocol mocks): a run
over OPC UA is the in-process run; security; the faults of a plant that cannot be read."""

from __future__ import annotations

import itertools
import threading

import numpy as np
import pytest
from asyncua import Client, ua

from idopt import Run, load_scenario
from idopt.cases import get_case_class
from idopt.plant import PlantUnavailable
from idopt.plant.opcua import OpcUaPlant, standard_node_map
from idopt.plant.opcua.config import standard_node_id

from .opcua_helpers import (
    TcpRelay,
    assert_same_records,
    client_security,
    connection,
    endpoint,
    free_port,
    plant_server,
    run_client,
    security_files,
    server_security,
)

pytestmark = pytest.mark.slow  # a real OPC UA server each
CSTR = load_scenario("cstr_paper")
SUBSEA = load_scenario("subsea_paper")


def case_of(scenario):
    return get_case_class(scenario.case).from_parameters(scenario.plant)


def records(run: Run) -> list[dict]:
    return [r.to_json() for r in run.records]


def in_process(scenario, algorithm: str, seed: int, cycles: int) -> list[dict]:
    run = Run(scenario, algorithm=algorithm, seed=seed, cycles=cycles)
    run.run()
    return records(run)


@pytest.mark.parametrize(("algorithm", "gradient"), [("jsdr", "plant estimate"), ("baseline", "probes")])
def test_cstr_over_opcua_is_the_in_process_run(algorithm, gradient):
    """Closed loop over OPC UA: every field of every record as in-process (same scenario, seed)."""
    case = case_of(CSTR)
    with plant_server(CSTR, seed=3) as server:
        nodes = standard_node_map(case, probe_step={"F1": CSTR.probe_step} if gradient == "probes" else None)
        plant = OpcUaPlant(connection(server.server.endpoint, nodes=nodes.model_dump()), case, applies_inputs=True)
        try:
            run = Run(CSTR, algorithm=algorithm, seed=3, cycles=12, plant=plant)
            run.run()
        finally:
            plant.close()
        assert server.server.counter == 12 and plant.last_counter == 12
    assert_same_records(records(run), in_process(CSTR, algorithm, 3, 12))
    assert records(run)[-1]["truth"] is not None and records(run)[-1]["economic_gap"] is not None


def test_subsea_over_opcua_is_the_in_process_run():
    """Two inputs, the reservoir pressure read from its node, the blend health of the truth."""
    case = case_of(SUBSEA)
    with plant_server(SUBSEA, seed=2) as server:
        plant = OpcUaPlant(connection(server.server.endpoint), case, applies_inputs=True)
        try:
            run = Run(SUBSEA, algorithm="ecm", seed=2, cycles=5, plant=plant)
            run.run()
        finally:
            plant.close()
    assert_same_records(records(run), in_process(SUBSEA, "ecm", 2, 5))


def test_sign_and_encrypt_with_a_user_token(tmp_path, monkeypatch):
    """Basic256Sha256 SignAndEncrypt only, certificates made now, a user-name token: the run is the
    in-process run; a wrong password, no security, an untrusted certificate are refused in words."""
    files = security_files(tmp_path)
    case = case_of(CSTR)
    monkeypatch.setenv("IDOPT_TEST_OPCUA_PASSWORD", "s3cret")
    with plant_server(CSTR, seed=1, security=server_security(files, {"rto": "s3cret"})) as server:
        ep = server.server.endpoint
        plant = OpcUaPlant(connection(ep, security=client_security(files)), case, applies_inputs=True)
        try:
            run = Run(CSTR, algorithm="baseline", seed=1, cycles=4, plant=plant)
            run.run()
        finally:
            plant.close()
        assert_same_records(records(run), in_process(CSTR, "baseline", 1, 4))

        def refused(conn) -> PlantUnavailable:
            p = OpcUaPlant(conn, case)
            try:
                with pytest.raises(PlantUnavailable) as info:
                    p.connect()
            finally:
                p.close()
            return info.value

        monkeypatch.setenv("IDOPT_TEST_OPCUA_PASSWORD", "wrong")
        wrong = refused(connection(ep, security=client_security(files)))
        assert wrong.kind == "security" and "BadUserAccessDenied" in str(wrong)
        open_channel = refused(connection(ep))
        assert open_channel.kind == "security" and "endpoints" in str(open_channel)
        rogue_cert, rogue_key = files["client_cert"].parent / "rogue.der", files["client_cert"].parent / "rogue.pem"
        from idopt.plant.opcua.certificates import make_certificate

        make_certificate(rogue_cert.parent, "rogue", "urn:idopt:client", server=False)
        monkeypatch.setenv("IDOPT_TEST_OPCUA_PASSWORD", "s3cret")
        rogue = refused(
            connection(ep, security=client_security(files, certificate=str(rogue_cert), private_key=str(rogue_key)))
        )
        assert rogue.kind == "security" and "BadCertificateUntrusted" in str(rogue)
        monkeypatch.delenv("IDOPT_TEST_OPCUA_PASSWORD")
        unset = refused(connection(ep, security=client_security(files)))
        assert "IDOPT_TEST_OPCUA_PASSWORD is not set" in str(unset)


def test_the_server_is_a_plant_its_nodes_say_what_they_are():
    """Units and ranges as properties, a steady-state flag, and a cycle after a write settles (or a timer)."""

    async def browse(ep: str) -> dict:
        async with Client(ep) as client:
            ns = await client.get_namespace_index("urn:idopt:plant")
            sp = client.get_node(ua.NodeId("Plant.Setpoints.F1", ns))
            out = {
                "range": await (await sp.get_child(ua.QualifiedName("EURange", 0))).read_value(),
                "unit": await (await sp.get_child(ua.QualifiedName("EngineeringUnits", 0))).read_value(),
                "step": await client.get_node(ua.NodeId("Plant.Probes.F1.ProbeStep", ns)).read_value(),
                "cycle": await client.get_node(ua.NodeId("Plant.CycleCounter", ns)).read_value(),
                "steady": await client.get_node(ua.NodeId("Plant.SteadyState", ns)).read_value(),
            }
            await sp.write_value(ua.DataValue(ua.Variant(7.5, ua.VariantType.Double)))
            return out

    with plant_server(CSTR, seed=1, settle=0.3) as server:
        facts = run_client(lambda: browse(server.server.endpoint))
        assert facts["range"] == ua.Range(0.1, 10.0) and facts["unit"].DisplayName.Text == "L/min"
        assert facts["step"] == CSTR.probe_step and facts["cycle"] == 1 and facts["steady"] is True
        server.call(lambda: server.server.wait_cycle(2, 30))
        assert server.server.history[-1].u[0] == 7.5 and server.server.writes == 1
    with plant_server(CSTR, seed=1, settle=None, period=0.05) as server:
        server.call(lambda: server.server.wait_cycle(3, 30))  # no write: the timer advances it


def test_a_server_that_is_down_holds_the_run_then_it_goes_on():
    case = case_of(CSTR)
    ep = endpoint(free_port())
    plant = OpcUaPlant(connection(ep), case, applies_inputs=True)
    run = Run(CSTR, algorithm="baseline", seed=5, cycles=3, plant=plant)
    try:
        with pytest.raises(PlantUnavailable) as info:
            run.step()
        assert info.value.kind == "connection" and f"cannot connect to {ep}" in str(info.value)
        assert run.cycle == 0 and not run.records
        with plant_server(CSTR, seed=5, endpoint=ep):
            run.run()
    finally:
        plant.close()
    assert_same_records(records(run), in_process(CSTR, "baseline", 5, 3))


@pytest.mark.parametrize(
    ("role", "node", "message"),
    [
        ("Cb", standard_node_id("Outputs", "Nope"), "does not exist on the server (BadNodeIdUnknown)"),
        ("Cb", standard_node_id("Info", "Case"), "holds String; it must hold a number"),
        ("Cb", "nsu=urn:not:there;s=Cb", "namespace urn:not:there of node nsu=urn:not:there;s=Cb (outputs.Cb) is not"),
    ],
)
def test_a_node_missing_or_of_the_wrong_type_is_named(role, node, message):
    case = case_of(CSTR)
    nodes = standard_node_map(case).model_dump()
    nodes["outputs"][role] = node
    with plant_server(CSTR, seed=1) as server:
        plant = OpcUaPlant(connection(server.server.endpoint, nodes=nodes), case)
        try:
            with pytest.raises(PlantUnavailable) as info:
                plant.connect()
        finally:
            plant.close()
    assert info.value.kind == "node_map" and info.value.source == f"outputs.{role}"
    assert message in str(info.value) and node in str(info.value)


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("bad", "outputs.Cb (nsu=urn:idopt:plant;s=Plant.Outputs.Cb) is BadSensorFailure at cycle 2"),
        ("frozen", "outputs.Cb (nsu=urn:idopt:plant;s=Plant.Outputs.Cb) is stale: last updated"),
        (7.5, "outputs.Cb = 7.5 at cycle 2 is outside its validity range [0, 2]"),
    ],
)
def test_data_that_cannot_be_used_are_not_used(fault, message):
    """A Bad, stale or out-of-range value: that plant cycle is skipped, the input held (written
    again), and the run's cycle is the plant's next one; no cycle of the run is lost."""
    case = case_of(CSTR)
    with plant_server(CSTR, seed=2) as server:
        plant = OpcUaPlant(
            connection(server.server.endpoint, validity={"Cb": {"lower": 0, "upper": 2}}), case, applies_inputs=True
        )
        try:
            run = Run(CSTR, algorithm="baseline", seed=2, cycles=3, plant=plant)
            run.step()
            server.server.faults[(2, "Plant.Outputs.Cb")] = fault
            with pytest.raises(PlantUnavailable) as info:
                run.step()
            assert info.value.kind == "data" and info.value.source == "outputs.Cb"
            assert message in str(info.value)
            assert run.cycle == 1 and plant.skipped == [2]
            run.step()
            run.step()
        finally:
            plant.close()
        history = {c.counter: c for c in server.server.history}
    got = records(run)
    assert [r["cycle"] for r in got] == [1, 2, 3]
    assert history[3].u[0] == history[2].u[0] == got[0]["u_next"]["F1"]  # held: the same input again
    for r, counter in zip(got, (1, 3, 4), strict=True):
        assert r["y_measured"]["Cb"] == history[counter].reading.observation.y[0]


def test_connection_lost_mid_cycle_no_cycle_lost_or_read_twice():
    """The cable is cut after the setpoints went out and before the cycle is read; the plant
    settles meanwhile. After the reconnect the run reads that cycle (once) and goes on exactly as
    the in-process run."""
    case = case_of(CSTR)
    with plant_server(CSTR, seed=4) as server, TcpRelay(server.server.port) as relay:
        plant = OpcUaPlant(connection(endpoint(relay.port)), case, applies_inputs=True)
        try:
            run = Run(CSTR, algorithm="ecm", seed=4, cycles=6, plant=plant)
            run.step()
            run.step()
            server.server.settle = None  # the next write does not advance the plant by itself
            failure: list[BaseException] = []
            stepper = threading.Thread(target=lambda: _catch(run.step, failure))
            stepper.start()
            server.call(lambda: server.server.wait_writes(2, 60))
            relay.cut()
            stepper.join(60)
            assert not stepper.is_alive() and isinstance(failure[0], PlantUnavailable)
            assert failure[0].kind == "connection" and run.cycle == 2
            server.call(server.server.advance)  # the plant settles at the written setpoints meanwhile
            server.server.settle = 0.0
            relay.restore()
            run.run()
        finally:
            plant.close()
        assert server.server.counter == 6 and server.server.writes == 5
        assert relay.connections == 2
    assert_same_records(records(run), in_process(CSTR, "ecm", 4, 6))


def test_the_server_goes_down_and_comes_back_mid_run():
    case = case_of(CSTR)
    with plant_server(CSTR, seed=6) as server:
        plant = OpcUaPlant(connection(server.server.endpoint), case, applies_inputs=True)
        try:
            run = Run(CSTR, algorithm="baseline", seed=6, cycles=5, plant=plant)
            run.step()
            run.step()
            server.call(server.server.stop)
            with pytest.raises(PlantUnavailable) as info:
                run.step()
            assert info.value.kind == "connection" and run.cycle == 2
            server.call(server.server.start)
            run.run()
        finally:
            plant.close()
    assert_same_records(records(run), in_process(CSTR, "baseline", 6, 5))


def test_setpoints_are_written_within_their_limits():
    """The rate-of-change and range limits bound every write; the record shows what was applied."""
    case = case_of(CSTR)
    with plant_server(CSTR, seed=1) as server:
        plant = OpcUaPlant(
            connection(server.server.endpoint, limits={"F1": {"max_step": 0.1, "lower": 7.9}}),
            case,
            applies_inputs=True,
        )
        try:
            run = Run(CSTR, algorithm="baseline", seed=1, cycles=4, plant=plant)
            run.run()
            current, limited = plant.limited(np.array([1.0]))
        finally:
            plant.close()
    applied = [r["u_applied"]["F1"] for r in records(run)]
    assert applied[0] == 8.0 and all(abs(b - a) <= 0.1 + 1e-12 for a, b in itertools.pairwise(applied))
    assert min(applied) >= 7.9 and applied[1] == pytest.approx(7.9)
    assert limited.values[0] == 7.9 and limited.limited["F1"] == "lower limit 7.9"
    assert current[0] == pytest.approx(7.9)


def _catch(fn, into: list[BaseException]) -> None:
    try:
        fn()
    except BaseException as exc:  # reported to the test thread
        into.append(exc)


def test_the_plant_server_command_with_security_on(tmp_path, monkeypatch):
    """``idopt plant-server --security DIR --user NAME`` in its own process, the client certificate
    made by ``idopt certificate``, the node map from ``--node-map``: the in-process run again."""
    import json
    import os
    import shutil
    import subprocess
    import sys
    import time

    pki = tmp_path / "pki"
    made = subprocess.run(
        [sys.executable, "-m", "idopt", "certificate", str(pki / "client"), "client"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert made.returncode == 0, made.stderr
    (pki / "trusted").mkdir()
    shutil.copy(pki / "client" / "client.der", pki / "trusted" / "client.der")
    ep, nodes = endpoint(free_port()), tmp_path / "nodes.json"
    log = (tmp_path / "plant-server.log").open("w")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "idopt",
            "plant-server",
            "cstr_paper",
            "--seed",
            "8",
            "--endpoint",
            ep,
            "--settle",
            "0",
            "--period",
            "0",
            "--security",
            str(pki),
            "--user",
            "rto",
            "--node-map",
            str(nodes),
        ],
        env={**os.environ, "IDOPT_PLANT_SERVER_PASSWORD": "s3cret"},
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    monkeypatch.setenv("IDOPT_TEST_OPCUA_PASSWORD", "s3cret")
    files = {
        "client_cert": pki / "client" / "client.der",
        "client_key": pki / "client" / "client.pem",
        "server_cert": pki / "server.der",
    }
    case = case_of(CSTR)
    try:
        deadline, plant = time.monotonic() + 180, None
        while plant is None:  # until the server listens (bounded)
            assert proc.poll() is None, (tmp_path / "plant-server.log").read_text()
            candidate = OpcUaPlant(
                connection(
                    ep, nodes=json.loads(nodes.read_text()) if nodes.exists() else None, security=client_security(files)
                ),
                case,
                applies_inputs=True,
            )
            try:
                candidate.connect()
                plant = candidate
            except PlantUnavailable:
                candidate.close()
                assert time.monotonic() < deadline, (tmp_path / "plant-server.log").read_text()
                time.sleep(0.2)
        try:
            run = Run(CSTR, algorithm="baseline", seed=8, cycles=3, plant=plant)
            run.run()
        finally:
            plant.close()
    finally:
        proc.terminate()
        proc.wait(30)
        log.close()
    assert_same_records(records(run), in_process(CSTR, "baseline", 8, 3))
    assert "Basic256Sha256 SignAndEncrypt" in (tmp_path / "plant-server.log").read_text()
