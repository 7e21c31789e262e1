"""The operator console's displays in a real browser: the true-state band after repairs, the API
docs offline, ISA-101 contrast and shapes, acknowledging the visible alarms, the layout at three
window sizes (with the screenshots the README shows).

Each test fails on any JavaScript error and on any request that leaves 127.0.0.1 (conftest.Guard).
"""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import pytest

from .conftest import SCREENSHOTS, new_ui
from .test_page import (
    DRAWN,
    assert_charts_drawn_honestly,
    expect,
    open_page,
    show_alarms,
    show_process,
    tid,
    wait_state,
)

pytestmark = pytest.mark.slow

SIZES = {"1366x768": (1366, 768), "1920x1080": (1920, 1080), "800": (800, 1000)}

CONTRAST = (Path(__file__).with_name("contrast.js")).read_text()  # WCAG 2 contrast of every text


def _client(ui) -> httpx.Client:
    return httpx.Client(base_url=ui.server.url, timeout=60)


def _finished_run(ui, body: dict) -> dict:
    with _client(ui) as client:
        run = client.post("/api/runs", json={**body, "pace": None, "start": True}).json()
        for _ in range(1200):
            got = client.get(f"/api/runs/{run['id']}").json()
            if got["status"] in ("finished", "stopped", "failed"):
                return got
            ui.page.wait_for_timeout(100)
    raise AssertionError(f"run {run['id']} did not finish")


def _watch_repairs_run(ui, records: int) -> tuple[dict, dict]:
    """Start a subsea_repairs baseline run as fast as it goes, watch it on the page until it has
    ``records`` cycles, stop it there; returns the run and the page's state once all is drawn."""
    with _client(ui) as client:
        run = client.post(
            "/api/runs", json={"scenario": "subsea_repairs", "algorithm": "baseline", "pace": None, "start": True}
        ).json()
    open_page(ui, f"/?run={run['id']}")
    wait_state(ui, f"s => s.runs[0].records >= {records}", timeout=300_000)
    ui.page.click(tid("stop-button"))
    # every record the page holds drawn in the belief chart: DRAWN alone also passes while a chart
    # is off screen, and a clean CI run once saw 456 of 457 drawn after the stop
    ui.page.locator(tid("belief-chart")).scroll_into_view_if_needed()
    drawn_all = "Object.values(s.beliefPoints)[0] === s.runs[0].records"
    return run, wait_state(ui, f"s => s.runs[0].status === 'stopped' && {DRAWN} && {drawn_all}")


def test_true_state_band_follows_the_plant_through_repairs(ui):
    """Issue 17: in subsea_repairs the unit is replaced 10 cycles after each shutdown; the band
    above the belief must show the renewed plant (from the records' true_state), where the
    scenario's schedule by run cycle says D2 for ever after cycle 201."""
    # Past the first shutdown and repair (about cycle 190 + 10): stop there, the rest is more of the same.
    run, _ = _watch_repairs_run(ui, 240)
    with _client(ui) as client:
        records = client.get(f"/api/runs/{run['id']}/cycles").json()
    repaired = [r["cycle"] for r in records[1:] if r["plant_cycle"] == 1]
    assert repaired, "the run must pass a repair"
    band = ui.page.evaluate("""() => {
        const gd = document.querySelector('[data-testid="belief-chart"] .plot');
        const at = {};
        for (const t of gd.data.filter(t => t.meta && t.meta.band))
            t.x.forEach((x, i) => { if (t.y[i] !== null) at[x] = t.meta.band; });
        // the 'unit replaced' overlay: a dashed line (x, x, gap) at each repair, half a cycle before it
        const line = gd.data.find(t => t.meta && t.meta.overlay === 'unit-replaced');
        const shapes = line.x.filter((x, i) => i % 3 === 0).map(x => x + 0.5);
        return {at, shapes};
    }""")
    drawn = {int(k): v for k, v in band["at"].items()}
    for r in records:
        expected = r["true_state"] if r["plant_state"] == "running" else None
        assert drawn.get(r["cycle"]) == expected, (r["cycle"], drawn.get(r["cycle"]), expected)
    after = repaired[0]
    assert drawn[after] == "H"  # the schedule by run cycle says D2 here: the old band was wrong
    assert band["shapes"] == repaired  # a dashed 'unit replaced' line at each repair
    # the cycles that came live (the page opened mid-run) lie inside the axes, drawn to the newest
    assert_charts_drawn_honestly(ui)
    ui.screenshot("06_subsea_repairs_true_state")


def test_a_new_stride_is_drawn_inside_the_axes(ui):
    """Past 400 cycles the page draws every other cycle (the stride doubles, the arrays Plotly holds
    are replaced, and drawn without a full replot): what it holds is still inside the axes and on
    screen to the newest cycle, and the cycles that follow are drawn too."""
    _, state = _watch_repairs_run(ui, 440)
    (drawn,) = state["beliefPoints"].values()
    (plotted,) = state["beliefPlotted"].values()
    assert drawn == state["runs"][0]["records"] >= 440 and drawn / 2 <= plotted < drawn / 2 + 2, state
    assert_charts_drawn_honestly(ui)


def test_api_docs_render_offline(ui):
    """Swagger UI and ReDoc from the service's own files: the guard aborts any other request."""
    page = ui.page
    page.goto(ui.server.url + "/docs")
    expect()(page.locator(".swagger-ui .info .title")).to_contain_text("idopt", timeout=30_000)
    expect()(page.locator(".swagger-ui .opblock").first).to_be_visible()
    page.goto(ui.server.url + "/redoc")
    expect()(page.locator("h1").first).to_contain_text("idopt", timeout=30_000)
    expect()(page.get_by_text("/api/runs").first).to_be_attached()
    ui.guard.check()


def test_contrast_shapes_and_no_hidden_tab_stops(ui):
    _finished_run(ui, {"scenario": "subsea_quick", "algorithm": "ecm", "seed": 1})
    group = None
    with _client(ui) as client:
        group = client.post("/api/groups", json={"scenario": "cstr_paper", "seed": 2, "pace": None}).json()
        for r in group["runs"]:
            client.post(f"/api/runs/{r['id']}/step")
    open_page(ui, f"/?group={group['id']}")
    wait_state(ui, f"s => s.runs.length === 3 && {DRAWN} && s.alarms.connection === 'open'")
    for view in ("process", "alarms"):
        (show_alarms if view == "alarms" else show_process)(ui)
        got = ui.page.evaluate(CONTRAST)
        assert got["checked"] > 30 and not got["bad"], (view, got)
    # Every priority badge has its shape and its label; the banner counts have shapes too.
    show_alarms(ui)
    badges = ui.page.locator(f"{tid('alarm-row')} {tid('alarm-priority')}")
    assert badges.count() >= 1
    for text in badges.evaluate_all("bs => bs.map(b => b.querySelector('svg path') ? b.textContent.trim() : '')"):
        assert text in ("CRIT", "HIGH", "MED", "LOW"), text
    assert ui.page.locator(f"{tid('banner-counts')} svg").count() >= 4
    # The models' colours differ in lightness (they read in greyscale), and none is an alarm colour.
    show_process(ui)
    fills = ui.page.evaluate("""() => document.querySelector('[data-testid="belief-chart"] .plot').data
        .filter(t => t.stackgroup).map(t => t.fillcolor)""")
    assert len(set(fills)) == 9 and not {"#c8102e", "#f28c00", "#ffd200", "#5fb4e0"} & set(fills)
    # Plotly's toolbar buttons are no tab stops.
    assert ui.page.locator(".modebar-btn").count() > 0
    assert ui.page.locator('.modebar-btn:not([tabindex="-1"])').count() == 0


def test_acknowledge_the_visible_alarms_with_a_filter(ui):
    run = _finished_run(ui, {"scenario": "subsea_quick", "algorithm": "baseline", "seed": 1})
    open_page(ui, f"/?run={run['id']}")
    show_alarms(ui)
    ui.page.check(tid("alarm-scope"))  # only the watched run's alarms
    rows = ui.page.locator(f'{tid("alarm-row")}[data-run-id="{run["id"]}"]')
    expect()(rows.first).to_be_visible()
    total = rows.count()
    assert total >= 2, "subsea_quick raises more than one alarm"
    # Filter to the critical ones: acknowledging the visible alarms acknowledges only those.
    ui.page.select_option(tid("alarm-priority-filter"), "critical")
    expect()(rows).to_have_count(1)
    ui.page.click(tid("ack-visible-button"))
    expect()(ui.page.locator("#dialog-title")).to_have_text("Acknowledge 1 visible alarm")
    ui.page.fill(tid("dialog-operator"), "B. Operator")
    ui.page.click(tid("dialog-confirm"))  # no comment: optional
    expect()(rows).to_have_count(0)  # returned to normal and acknowledged: closed
    ui.page.select_option(tid("alarm-priority-filter"), "")
    expect()(rows).to_have_count(total - 1)
    # Sorting by cycle, then back to the operator's order on a third click.
    ui.page.click(tid("sort-cycle"))
    cycles = rows.evaluate_all("rs => rs.map(r => parseInt(r.querySelector('[data-testid=alarm-cycle]').textContent))")
    assert cycles == sorted(cycles)
    with _client(ui) as client:
        alarms = client.get("/api/alarms", params={"run_id": run["id"]}).json()
    closed = [a for a in alarms if a["priority"] == "critical"]
    assert closed[0]["state"] == "normal" and closed[0]["acked_by"] == "B. Operator"


def test_main_views_at_three_sizes(chromium, server):
    """The run, group and alarm views at 1366x768, 1920x1080 and 800 px wide: the header with the
    banner never scrolls away, and at 1366x768 the belief chart and the banner show together."""
    with httpx.Client(base_url=server.url, timeout=60) as client:
        run = client.post(
            "/api/runs", json={"scenario": "subsea_quick", "algorithm": "ecm", "seed": 1, "pace": None, "start": True}
        ).json()
        group = client.post(
            "/api/groups", json={"scenario": "cstr_paper", "seed": 2, "pace": None, "start": True}
        ).json()
        deadline = time.monotonic() + 300
        for r in [run, *group["runs"]]:
            while client.get(f"/api/runs/{r['id']}").json()["status"] != "finished":
                assert time.monotonic() < deadline, f"run {r['id']} did not finish"
                time.sleep(0.1)
    for name, (width, height) in SIZES.items():
        context, ui = new_ui(chromium, server)
        try:
            ui.page.set_viewport_size({"width": width, "height": height})
            for view, path in (("run", f"/?run={run['id']}"), ("group", f"/?group={group['id']}")):
                open_page(ui, path)
                wait_state(ui, f"s => {DRAWN}")
                header = ui.page.locator(tid("header")).bounding_box()
                banner = ui.page.locator(tid("alarm-banner")).bounding_box()
                belief = ui.page.locator(tid("belief-chart")).first.bounding_box()
                assert header["y"] == 0 and banner["y"] + banner["height"] <= header["height"] + 1
                if name == "1366x768":
                    # the banner and at least 200 px of the belief chart above the fold
                    assert belief["y"] + 200 <= height, (view, belief)
                scrolled = ui.page.evaluate("() => { window.scrollTo(0, 900); return window.scrollY; }")
                if name != "1920x1080":
                    assert scrolled > 0, "the page is longer than the window"
                assert ui.page.locator(tid("header")).bounding_box()["y"] == 0  # fixed: it never scrolls
                ui.page.evaluate("window.scrollTo(0, 0)")
                shot(ui, f"{view}_{name}")
            show_alarms(ui)
            shot(ui, f"alarms_{name}")
            ui.guard.check()
        finally:
            context.close()


def shot(ui, stem: str) -> None:
    """A screenshot of the window as the operator sees it (not the full page: the header is fixed)."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    ui.page.screenshot(path=str(SCREENSHOTS / f"views_{stem}.png"))
