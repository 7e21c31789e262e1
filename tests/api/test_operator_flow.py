"""The full operator flow: load a scenario, start a comparison group, stream cycles, see the
shutdown alarm, acknowledge it, find it in the audit trail."""

from .conftest import SUBSEA_QUICK, receive_json, upload, wait_for


def test_comparison_group_to_shutdown_and_acknowledgement(client):
    assert upload(client, SUBSEA_QUICK)["name"] == "subsea_quick"
    # Created paused and started once the stream is open, so the shutdown is a live message.
    r = client.post("/api/groups", json={"scenario": "subsea_quick", "seed": 1, "as_fast_as_possible": True})
    assert r.status_code == 201, r.text
    group = r.json()
    assert [run["algorithm"] for run in group["runs"]] == ["baseline", "ecm", "jsdr"]
    assert len({run["seed"] for run in group["runs"]}) == 1
    jsdr = group["runs"][2]
    assert jsdr["info"]["models"] == ["H", "D1", "D2"] and jsdr["info"]["schedule"][6]["state"] == "D2"

    with client.websocket_connect(f"/ws/runs/{jsdr['id']}") as ws:
        hello = receive_json(ws, "the hello")
        assert hello["type"] == "hello"
        snapshot = receive_json(ws, "the snapshot")
        assert snapshot["type"] == "snapshot" and snapshot["run"]["id"] == jsdr["id"] and snapshot["cycles"] == []
        assert client.post(f"/api/groups/{group['id']}/start").status_code == 200
        seqs = [snapshot["seq"]]
        shutdown = None
        while shutdown is None:
            msg = receive_json(ws, "the cycle that raises the shutdown alarm")
            seqs.append(msg["seq"])
            if msg["type"] == "cycle":
                data = msg["data"]
                assert set(data["belief"]) == {"H", "D1", "D2"} and "u_next" in data and "phi" in data
                shutdown = next((a for a in msg["alarms"] if a["kind"] == "shutdown"), None)
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # one message per seq, in order
    assert shutdown["priority"] == "critical" and shutdown["state"] == "unacknowledged"

    listed = client.get("/api/alarms", params={"run_id": jsdr["id"], "state": "unacknowledged"}).json()
    assert listed[0]["id"] == shutdown["id"]  # critical first
    body = {"operator": "A. Operator", "comment": "shutdown confirmed, vessel booked"}
    acked = client.post(f"/api/alarms/{shutdown['id']}/acknowledge", json=body)
    assert acked.status_code == 200 and acked.json()["state"] == "acknowledged"
    again = client.post(f"/api/alarms/{shutdown['id']}/acknowledge", json=body)
    assert again.status_code == 200 and again.json()["acked_at"] == acked.json()["acked_at"]  # idempotent

    trail = client.get("/api/alarms/audit", params={"alarm_id": shutdown["id"]}).json()
    assert [(e["action"], e["actor"]) for e in trail] == [("activate", "engine"), ("acknowledge", "A. Operator")]
    assert trail[1]["comment"] == body["comment"] and trail[1]["to_state"] == "acknowledged"

    runs = wait_for(
        lambda: (
            (rs := client.get("/api/runs", params={"group_id": group["id"]}).json())
            and all(r["status"] == "finished" for r in rs)
            and rs
        )
    )
    assert all(r["shutdown_cycle"] is not None for r in runs)
    cycles = client.get(f"/api/runs/{jsdr['id']}/cycles").json()
    assert len(cycles) == 40 and cycles[-1]["plant_state"] == "shutdown"
    ecm_cycles = client.get(f"/api/runs/{runs[1]['id']}/cycles").json()
    assert cycles[0]["y_measured"] == ecm_cycles[0]["y_measured"]  # the same noise for every algorithm


def test_group_list_records_and_case_rules(client):
    upload(client, SUBSEA_QUICK)
    group = client.post("/api/groups", json={"scenario": "subsea_quick", "seed": 2, "as_fast_as_possible": True}).json()
    # The baseline first, to its end: then every cycle of the others finds the baseline's (their
    # runs step in parallel processes, so which is ahead would otherwise depend on the machine).
    baseline = group["runs"][0]["id"]
    client.post(f"/api/runs/{baseline}/start")
    wait_for(lambda: client.get(f"/api/runs/{baseline}").json()["status"] == "finished")
    for r in group["runs"][1:]:
        client.post(f"/api/runs/{r['id']}/start")
    info = group["runs"][0]["info"]
    assert info["shutdown"] == {"model": "D2", "consecutive": 5} and info["maintenance"]["cycle"] == 40
    listed = client.get("/api/groups").json()
    assert [g["id"] for g in listed] == [group["id"]] and len(listed[0]["runs"]) == 3
    runs = wait_for(
        lambda: (
            (rs := client.get("/api/runs", params={"group_id": group["id"]}).json())
            and all(r["status"] == "finished" for r in rs)
            and rs
        )
    )
    base, ecm = (client.get(f"/api/runs/{r['id']}/cycles").json() for r in runs[:2])
    # phi minus the baseline's phi at the same cycle, stored with the record once the baseline had it
    diffs = [
        (e["phi_vs_baseline"], e["phi"] - b["phi"])
        for e, b in zip(ecm, base, strict=True)
        if e.get("phi_vs_baseline") is not None
    ]
    operating = [e for e in ecm if e.get("phi") is not None]  # shut down: no phi
    assert diffs and len(diffs) == len(operating) and all(abs(d - expected) < 1e-12 for d, expected in diffs)
    assert all(c["phi_vs_baseline"] is None for c in base)
    with client.websocket_connect("/ws/alarms?resume_from=0") as ws:
        receive_json(ws, "the hello")
        msg = receive_json(ws, "the first alarm of the backlog")
        assert msg["type"] == "alarm" and msg["audit"]["actor"] == "engine"
