"""The approval control on the page, against ``idopt serve --plant-server``: a supervised run of the
simulated plant served over OPC UA beside the service; the operator approves one change and
rejects the next from the page."""

from __future__ import annotations

import re

import httpx
import pytest

from tests.api.server import Server
from tests.opcua_helpers import endpoint, free_port

from .conftest import new_ui

pytestmark = pytest.mark.slow


def tid(name: str) -> str:
    return f'[data-testid="{name}"]'


def test_approve_and_reject_a_setpoint_change_from_the_page(chromium, tmp_path):
    from playwright.sync_api import expect

    ep = endpoint(free_port())
    srv = Server(
        tmp_path / "data",
        env={"IDOPT_PLANT_SERVER_ENDPOINT": ep, "IDOPT_PLANT_SERVER_SETTLE": "0", "IDOPT_PLANT_SERVER_PERIOD": "null"},
    )
    srv.args = ["serve", "--port", str(srv.port), "--plant-server", "cstr_paper"]
    srv.start(timeout=120)
    context, ui = new_ui(chromium, srv)
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as api:
            facts = api.get("/api/plant-server").json()
            assert facts["endpoint"] == ep
            plant = {"opcua": {**facts["plant"]["opcua"], "limits": {"F1": {"max_step": 0.25}}}}
            run = api.post(
                "/api/runs",
                json={"scenario": "cstr_paper", "algorithm": "baseline", "seed": 2, "plant": plant, "start": True},
            ).json()
            page = ui.page
            page.goto(f"{srv.url}/?run={run['id']}")
            panel = page.locator(tid("approval-panel"))
            expect(panel).to_be_visible(timeout=120_000)
            expect(page.locator(tid("approval-status"))).to_contain_text(
                "Cycle 1: a setpoint change waits", timeout=120_000
            )
            f1 = '[data-input="F1"]'
            expect(page.locator(tid("approval-current") + f1)).to_have_text("8")
            expect(page.locator(tid("approval-limited") + f1)).to_have_text("rate limit 0.25 per write")
            proposed = page.locator(tid("approval-proposed") + f1).inner_text()
            ui.screenshot("approval-pending")

            page.locator(tid("approval-approve")).click()
            expect(page.locator(tid("approval-error"))).to_contain_text("operator: enter your name")
            page.fill(tid("approval-operator"), "A. Operator")
            page.locator(tid("approval-approve")).click()
            expect(page.locator(tid("approval-status"))).to_contain_text(
                "Cycle 2: a setpoint change waits", timeout=120_000
            )
            written = api.get(f"/api/runs/{run['id']}/approvals", params={"status": "written"}).json()
            assert written[0]["decided_by"] == "A. Operator" and str(written[0]["written"]["F1"]) in proposed
            cycles = api.get(f"/api/runs/{run['id']}/cycles").json()
            assert cycles[1]["u_applied"] == written[0]["written"]

            page.locator(tid("approval-reject")).click()
            expect(page.locator(tid("approval-error"))).to_contain_text("comment: say why")
            page.fill(tid("approval-comment"), "hold for the lab sample")
            page.locator(tid("approval-reject")).click()
            expect(page.locator(tid("approval-status"))).to_contain_text(
                re.compile("rejected by A. Operator"), timeout=60_000
            )
            expect(page.locator(f'{tid("approval-history")} li[data-action="rejected"]')).to_contain_text(
                "hold for the lab sample"
            )
            ui.screenshot("approval-rejected")
            trail = [e["action"] for e in api.get("/api/approvals/audit", params={"run_id": run["id"]}).json()]
            assert trail == ["proposed", "approved", "written", "proposed", "rejected"]
        ui.guard.check()
    finally:
        context.close()
        srv.stop()
