"""The operator page in a real browser (headless Chromium via Playwright) against a real service.

Each test fails on any JavaScript error on the page and on any request that leaves 127.0.0.1
(see conftest.Guard), and saves a full-page screenshot to artifacts/screenshots/.
"""

from __future__ import annotations

import contextlib
import json
import re

import httpx
import pytest

from tests.api.conftest import wait_for
from tests.api.server import Server

from .conftest import new_ui

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]  # a server and Chromium per module

#: Chromium's own console line for a response the test provokes on purpose
HTTP_ERROR_LINE = r"Failed to load resource: the server responded with a status of {}"


def expect():
    from playwright.sync_api import expect as _expect

    return _expect


#: every chart drawn, and those on screen with every record they have (off screen a chart waits)
DRAWN = "s.charts.length > 0 && s.charts.every(c => c.created && (!c.dirty || !c.onScreen))"


def tid(name: str) -> str:
    return f'[data-testid="{name}"]'


def open_page(ui, path: str = "/") -> None:
    ui.page.goto(ui.server.url + path)
    ui.page.wait_for_function("() => document.body.dataset.ready === 'true'")


def show_alarms(ui) -> None:
    ui.page.click(tid("tab-alarms"))
    expect()(ui.page.locator(tid("alarm-panel"))).to_be_visible()


def show_process(ui) -> None:
    ui.page.click(tid("tab-process"))
    expect()(ui.page.locator(tid("view-process"))).to_be_visible()


def choose(
    ui,
    *,
    scenario: str,
    algorithm: str | None = None,
    group: bool = False,
    seed: int | None = None,
    pace: float | None = None,
) -> None:
    page = ui.page
    page.check(tid("mode-group") if group else tid("mode-run"))
    page.select_option(tid("scenario-select"), scenario)
    if algorithm is not None:
        page.select_option(tid("algorithm-select"), algorithm)
    page.fill(tid("seed-input"), "" if seed is None else str(seed))
    if pace is None:
        page.check(tid("fast-checkbox"))
    else:
        page.uncheck(tid("fast-checkbox"))
        page.fill(tid("pace-input"), str(pace))


def wait_state(ui, predicate_js: str, arg=None, timeout: float = 60_000):
    """Wait until ``predicate_js(state, arg)`` holds for window.idoptPage.state()."""
    ui.page.wait_for_function(
        f"([arg]) => {{ const s = window.idoptPage.state(); return ({predicate_js})(s, arg); }}",
        arg=[arg],
        timeout=timeout,
    )
    return ui.state()


def plotly_points(ui) -> list[dict]:
    """What Plotly holds and draws in each belief chart, read from the DOM."""
    return ui.page.evaluate("""() => [...document.querySelectorAll('[data-testid="belief-chart"]')].map(fig => {
        const gd = fig.querySelector('.plot');
        const areas = gd.data.filter(t => t.stackgroup);
        const svgTraces = gd.querySelectorAll('.scatterlayer .trace').length;
        const fills = [...gd.querySelectorAll('.scatterlayer .trace path.js-fill')]
            .map(p => (p.getAttribute('d') || '').length);
        const markers = gd.querySelectorAll('.scatterlayer .trace .points path.point').length;
        return {run: fig.dataset.runId, algorithm: fig.dataset.algorithm, points: areas.map(t => t.x.length),
                svgTraces, fillLength: Math.max(0, ...fills), markers,
                yTitle: gd._fullLayout.yaxis.title.text, xTitle: gd._fullLayout.xaxis.title.text};
    })""")


def axis_titles(ui, testid: str) -> list[str]:
    return ui.page.evaluate(
        """(testid) => {
        const gd = document.querySelector(`[data-testid="${testid}"] .plot`);
        return Object.keys(gd._fullLayout).filter(k => /^[xy]axis\\d*$/.test(k))
            .map(k => gd._fullLayout[k].title.text);
    }""",
        testid,
    )


#: Problems of the charts as drawn, [] when none: a point Plotly holds outside its axis's range
#: (the page draws new cycles without a replot while they fall inside the axes' ranges, and must
#: replot when one does not), and a line whose SVG path does not end at its newest point (what
#: Plotly holds is on screen).
CHART_PROBLEMS = r"""() => [...document.querySelectorAll('figure.chart .plot')].filter(gd => gd.data && gd._fullLayout)
    .flatMap(gd => {
        const fig = gd.closest('figure').dataset.testid, fl = gd._fullLayout, bad = [];
        const axis = (t, l) => fl[l + 'axis' + ((t[l + 'axis'] || l).slice(1))];
        gd.data.forEach((t, i) => {
            const ya = axis(t, 'y'), xa = axis(t, 'x');
            const lo = Math.min(...ya.range), hi = Math.max(...ya.range);
            (t.y || []).forEach((v, j) => {
                if (typeof v === 'number' && !t.stackgroup && (v < lo || v > hi))
                    bad.push(`${fig}: ${t.name} y=${v} at x=${t.x[j]} outside [${lo}, ${hi}]`);
            });
            const n = (t.x || []).length;
            if (!String(t.mode).includes('lines') || n < 2 || t.y[n - 1] === null || t.y[n - 2] === null) return;
            const g = [...gd.querySelectorAll('.scatterlayer .trace')].find(e => e.__data__[0].trace.index === i);
            const lines = g ? [...g.querySelectorAll('path.js-line')] : [];  // one per stretch without a gap
            const d = lines.length && lines[lines.length - 1].getAttribute('d');
            if (!d) return;
            const last = [...d.matchAll(/[ML]([-\d.e]+),([-\d.e]+)/g)].pop();
            if (!last || Math.abs(Number(last[1]) - xa.c2p(t.x[n - 1])) > 1.5)
                bad.push(`${fig}: ${t.name}'s line ends at ${last && last[1]} px, `
                    + `its newest point x=${t.x[n - 1]} is at ${xa.c2p(t.x[n - 1])} px`);
        });
        return bad;
    })"""


def assert_charts_drawn_honestly(ui, timeout: float = 15_000) -> None:
    """Every point Plotly holds lies inside its axes, and every line is drawn to its newest point
    (within ``timeout``: a chart on screen draws what it holds within a frame or two)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    with contextlib.suppress(PlaywrightTimeout):  # the problems are reported below
        ui.page.wait_for_function(f"() => ({CHART_PROBLEMS})().length === 0", timeout=timeout)
    assert ui.page.evaluate(CHART_PROBLEMS) == []


def test_comparison_group_fills_three_belief_charts(ui):
    open_page(ui)
    choose(ui, scenario="cstr_paper", group=True, seed=2)
    ui.page.click(tid("start-button"))

    state = wait_state(ui, "s => s.view && s.view.kind === 'group'")
    assert re.search(r"[?&]group=\d+", ui.page.url), ui.page.url
    assert sorted(r["algorithm"] for r in state["runs"]) == ["baseline", "ecm", "jsdr"]
    expect()(ui.page.locator(tid("belief-chart"))).to_have_count(3)
    # The three charts fill with points as cycles arrive; cstr_paper has 50 cycles.
    state = wait_state(
        ui,
        "s => { const v = Object.values(s.beliefPoints); return v.length === 3 && v.every(n => n >= 50); }",
        timeout=120_000,
    )
    assert set(state["beliefPoints"].values()) == {50}
    assert all(r["connection"] == "open" for r in state["runs"])
    wait_state(ui, "s => s.runs.every(r => r.status === 'finished')")

    charts = plotly_points(ui)
    assert [c["algorithm"] for c in charts] == ["baseline", "ecm", "jsdr"]
    for c in charts:
        assert c["points"] == [50] * 9, c  # one stacked area per candidate model M11..M33, 50 cycles each
        assert c["svgTraces"] >= 9 and c["fillLength"] > 200 and c["markers"] >= 40, c
        assert "belief" in c["yTitle"] and "cycle" in c["xTitle"]
    # The baseline's belief is a monitor (its records: belief_monitor_only), not its identification:
    # its chart says so in the title and the hover; ECM's and JSDR's identify by theirs.
    shown = ui.page.evaluate("""() => [...document.querySelectorAll('[data-testid="belief-chart"]')].map(f => {
        const gd = f.querySelector('.plot');
        return {flag: f.dataset.monitorOnly, title: gd.querySelector('.gtitle').textContent,
                hover: gd.data.filter(t => t.stackgroup).map(t => t.hovertemplate)}; })""")
    assert [s["flag"] for s in shown] == ["true", "false", "false"], shown
    assert "monitor only (not used by the baseline)" in shown[0]["title"], shown[0]
    assert all("monitor only" in h for h in shown[0]["hover"]), shown[0]
    assert not any("monitor only" in s["title"] or "monitor only" in "".join(s["hover"]) for s in shown[1:]), shown
    # Shared-axis comparison charts, the three algorithms overlaid, with units on every axis.
    inputs = axis_titles(ui, "inputs-chart")
    assert "F1 (L/min)" in inputs
    economics = axis_titles(ui, "economics-chart")
    assert any("mol/L" in t and "baseline" in t for t in economics), economics
    names = ui.page.evaluate("""() => document.querySelector('[data-testid="inputs-chart"] .plot').data
        .map(t => t.name)""")
    assert {"baseline", "ECM", "JSDR", "plant optimum"} <= set(names)
    rows = ui.page.locator(tid("status-row"))
    expect()(rows).to_have_count(3)
    expect()(rows.first.locator('[data-field="cycle"] .v')).to_have_text("50 / 50")
    # The baseline is labelled by its least total modifier, ECM and JSDR by their belief.
    expect()(rows.nth(0).locator('[data-field="identified"]')).to_contain_text("least total modifier")
    expect()(rows.nth(1).locator('[data-field="identified"]')).to_contain_text("belief")
    assert "belief" not in rows.nth(0).locator('[data-field="identified"]').inner_text()
    # Finished: no control applies any more.
    assert ui.state()["controls"] == {"toggle": None, "step": False, "stop": False}
    expect()(ui.page.locator(tid("toggle-button"))).to_be_disabled()
    ui.screenshot("01_comparison_group_cstr")

    # A reload comes back to the group (?group=) with the three charts back-filled.
    group_id = state["view"]["id"]
    ui.page.reload()
    state = wait_state(
        ui,
        "(s, arg) => s.view && s.view.kind === 'group' && s.view.id === arg[0]"
        " && Object.values(s.beliefPoints).length === 3"
        " && Object.values(s.beliefPoints).every(n => n === 50)",
        [group_id],
    )
    assert all(r["snapshots"] == 1 for r in state["runs"])


def test_subsea_shutdown_alarm_is_acknowledged_from_the_page(ui):
    page = ui.page
    open_page(ui)
    choose(ui, scenario="subsea_quick", algorithm="baseline", seed=1)
    page.click(tid("create-button"))
    run_id = wait_state(ui, "s => s.view && s.view.kind === 'run'")["view"]["id"]
    assert f"run={run_id}" in page.url
    # Step by step (the run waits in between: nothing races the test) until the plant shuts down.
    banner = page.locator(tid("alarm-banner"))
    streak = 0
    for n in range(1, 31):
        page.click(tid("step-button"))
        state = wait_state(ui, "(s, n) => s.runs[0].records === n && s.runs[0].status === 'paused'", n)
        streak = streak + 1 if state["runs"][0]["identified"] == "D2" else 0
        if streak == 5:  # subsea_quick shuts down after 5 D2 identifications in a row
            break

    # The banner in the fixed header names the most urgent unacknowledged alarm: the shutdown.
    expect()(banner.locator(tid("banner-top"))).to_have_attribute("data-priority", "critical")
    expect()(banner.locator(tid("alarm-priority"))).to_contain_text("CRIT")
    expect()(banner.locator(tid("count-critical"))).to_have_attribute("data-unacked", "1")
    assert banner.locator(tid("alarm-priority") + " svg").count() == 1  # a shape, not colour alone
    plant = page.locator(f'{tid("status-row")} [data-field="plant"]')
    expect()(plant).to_contain_text("D2 5 of 5 in a row")
    page.click(tid("step-button"))  # the next cycle finds the plant shut down
    expect()(plant).to_contain_text("SHUT DOWN")

    show_alarms(ui)
    row = page.locator(f'{tid("alarm-row")}[data-run-id="{run_id}"][data-kind="shutdown"]')
    expect()(row).to_have_count(1)
    expect()(row).to_have_attribute("data-state", "unacknowledged")
    expect()(row).to_have_attribute("data-priority", "critical")
    expect()(row.locator(tid("alarm-state"))).to_have_text("Active, not acknowledged")
    expect()(row.locator(tid("alarm-what"))).to_have_text("Plant shut down")
    assert re.fullmatch(r"\d\d:\d\d:\d\d", row.locator(tid("alarm-time")).inner_text())
    marker = row.locator(tid("unack-marker"))
    expect()(marker).to_be_visible()
    assert marker.locator(".blink").evaluate("e => getComputedStyle(e).animationName") == "blink"
    # Priority first: the critical shutdown heads the table.
    expect()(page.locator(tid("alarm-row")).first).to_have_attribute("data-kind", "shutdown")
    alarm_id = row.get_attribute("data-alarm-id")

    # Escape cancels the dialog and changes nothing; focus goes back to the button.
    ack = row.get_by_role("button", name=re.compile("^Acknowledge"))
    ack.click()
    dialog = page.locator(tid("alarm-dialog"))
    expect()(dialog).to_be_visible()
    assert page.evaluate("document.activeElement.id") in ("dialog-operator", "dialog-comment")
    page.keyboard.press("Escape")
    expect()(dialog).to_be_hidden()
    expect()(row).to_have_attribute("data-state", "unacknowledged")
    assert page.evaluate("document.activeElement.dataset.focusKey") == f"acknowledge-{alarm_id}"

    # The operator's name is required (the comment is optional): the dialog says so in words.
    page.keyboard.press("Enter")  # the focused Acknowledge button opens the dialog again
    expect()(dialog).to_be_visible()
    page.fill(tid("dialog-operator"), "")
    page.click(tid("dialog-confirm"))
    expect()(page.locator(tid("dialog-error"))).to_contain_text("operator name")
    expect()(dialog).to_be_visible()
    page.fill(tid("dialog-operator"), "A. Operator")
    page.fill(tid("dialog-comment"), "compressor inspection requested")
    page.click(tid("dialog-confirm"))
    expect()(dialog).to_be_hidden()
    expect()(row).to_have_attribute("data-state", "acknowledged")
    expect()(row.locator(tid("unack-marker"))).to_have_count(0)
    expect()(row).to_contain_text("acknowledged by A. Operator")
    with httpx.Client(base_url=ui.server.url, timeout=10) as client:
        alarm = client.get(f"/api/alarms/{alarm_id}").json()
    assert alarm["state"] == "acknowledged" and alarm["acked_by"] == "A. Operator"
    page.click(tid("alarm-list-history"))
    audit = page.locator(f'{tid("audit-row")}[data-alarm-id="{alarm_id}"][data-action="acknowledge"]')
    expect()(audit).to_have_count(1)
    expect()(audit).to_have_attribute("data-to-state", "acknowledged")
    expect()(audit).to_contain_text("A. Operator")
    expect()(audit).to_contain_text("compressor inspection requested")
    page.click(tid("alarm-list-active"))

    # The run ends: its alarms return to normal; the shutdown acknowledged before is closed.
    page.click(tid("stop-button"))
    wait_state(ui, "s => s.runs[0].status === 'stopped'")
    expect()(row).to_have_count(0)
    left = page.locator(f'{tid("alarm-row")}[data-run-id="{run_id}"]')
    expect()(left.first).to_have_attribute("data-state", "rtn_unacknowledged")
    assert all(s == "rtn_unacknowledged" for s in left.evaluate_all("rs => rs.map(r => r.dataset.state)"))
    ui.screenshot("02_subsea_alarms")

    # With reduced motion the unacknowledged marker does not blink: a strong static one instead.
    page.emulate_media(reduced_motion="reduce")
    other = left.first
    expect()(other.locator(".static-marker")).to_be_visible()
    expect()(other.locator(".blink")).to_be_hidden()

    # Shelve one (a reason is required): it moves to the shelved list; unshelved, it has returned
    # to normal, so it leaves both lists.
    other_id = other.get_attribute("data-alarm-id")
    other = page.locator(f'{tid("alarm-row")}[data-alarm-id="{other_id}"]')
    other.get_by_role("button", name=re.compile("^Shelve")).click()
    expect()(page.locator(tid("dialog-minutes"))).to_be_visible()
    expect()(page.locator(tid("dialog-operator"))).to_have_value("A. Operator")  # remembered
    page.click(tid("dialog-confirm"))
    expect()(page.locator(tid("dialog-error"))).to_contain_text("reason")
    page.fill(tid("dialog-comment"), "known: the unit is shut down")
    page.fill(tid("dialog-minutes"), "30")
    page.click(tid("dialog-confirm"))
    expect()(other).to_have_count(0)
    page.click(tid("alarm-list-shelved"))
    expect()(other).to_have_attribute("data-state", "shelved")
    other.get_by_role("button", name=re.compile("^Unshelve")).click()
    expect()(page.locator(tid("dialog-minutes"))).to_be_hidden()
    page.click(tid("dialog-confirm"))  # the comment is optional here
    expect()(other).to_have_count(0)
    page.click(tid("alarm-list-active"))
    expect()(other).to_have_count(0)

    # The name is remembered by this browser: a reload (and a new tab) still has it.
    page.reload()
    page.wait_for_function("() => document.body.dataset.ready === 'true'")
    assert page.evaluate("localStorage.getItem('idopt.operator')") == "A. Operator"

    # The subsea charts: the true state behind the belief, P_co against 10 MPa.
    show_process(ui)
    wait_state(ui, "s => s.runs.length === 1 && s.runs[0].records > 0 && s.renders > 0")
    names = page.evaluate("""() => document.querySelector('[data-testid="belief-chart"] .plot').data
        .filter(t => t.meta && t.meta.band).map(t => t.meta.band)""")
    assert "H" in names and "D2" in names, names
    # The shutdown: a grey band over the cycles the records say the plant was shut down, named in
    # the legend (a trace: a layout shape with a label would be laid out anew at every redraw).
    band = page.evaluate("""() => { const gd = document.querySelector('[data-testid="belief-chart"] .plot');
        const t = gd.data.find(t => t.meta && t.meta.overlay === 'shutdown');
        const shown = [...gd.querySelectorAll('.legendtext')].map(n => n.textContent);
        return {name: t.name, x: t.x.filter(x => x !== null), shown}; }""")
    with httpx.Client(base_url=ui.server.url, timeout=30) as client:
        records = client.get(f"/api/runs/{run_id}/cycles").json()
    down = [r["cycle"] for r in records if r["plant_state"] == "shutdown"]
    assert down and band["name"] == "plant shut down" and "plant shut down" in band["shown"], band
    assert min(band["x"]) == down[0] - 0.5 and max(band["x"]) == down[-1] + 0.5, (band, down)
    constraints = axis_titles(ui, "constraints-chart")
    assert "P_co (MPa)" in constraints, constraints
    limit = page.evaluate("""() => document.querySelector('[data-testid="constraints-chart"] .plot')
        ._fullLayout.shapes.filter(s => s.type === 'line' && s.y0 === 10 && s.y1 === 10).length""")
    assert limit == 1
    assert any("production" in t for t in axis_titles(ui, "economics-chart"))


def test_status_strip_counts_towards_the_shutdown_and_shows_maintenance(ui):
    """Stepping a subsea run from the page: the strip says how many D2 identifications in a row the
    shutdown rule has seen (of 5) and when the scheduled maintenance is due (cycle 40)."""
    page = ui.page
    open_page(ui)
    choose(ui, scenario="subsea_quick", algorithm="baseline", seed=1, pace=4)
    page.click(tid("create-button"))
    wait_state(ui, "s => s.view && s.runs[0].status === 'created'")
    plant = page.locator(f'{tid("status-row")} [data-field="plant"]')
    assert ui.state()["controls"] == {"toggle": "start", "step": True, "stop": True}
    expect()(page.locator(tid("toggle-button"))).to_have_text("Run")
    for n in range(1, 9):
        page.click(tid("step-button"))
        wait_state(ui, "(s, n) => Object.values(s.beliefPoints)[0] === n && s.runs[0].status === 'paused'", n)
    assert ui.state()["controls"] == {"toggle": "resume", "step": True, "stop": True}
    expect()(page.locator(tid("toggle-button"))).to_have_text("Resume")
    expect()(plant).to_contain_text(re.compile(r"D2 [1-4] of 5 in a row"))
    expect()(plant).to_contain_text("maintenance due at cycle 40")


def test_group_whose_baseline_alone_has_cycles_draws_without_errors(ui):
    """The first draw of the comparison charts can find the baseline with cycles and ECM and JSDR
    with none yet (their snapshots arrive a moment later): the difference row then has no point."""
    with httpx.Client(base_url=ui.server.url, timeout=30) as client:
        group = client.post("/api/groups", json={"scenario": "cstr_paper", "seed": 2}).json()
        baseline = next(r for r in group["runs"] if r["algorithm"] == "baseline")
        for _ in range(3):
            assert client.post(f"/api/runs/{baseline['id']}/step").status_code == 200
        wait_for(
            lambda: client.get(f"/api/runs/{baseline['id']}").json()["cycles"] >= 3,
            what="the baseline's three stepped cycles",
        )
    ui.page.goto(f"{ui.server.url}/?group={group['id']}")
    state = wait_state(
        ui,
        "s => s.view && s.view.kind === 'group' && s.runs.length === 3"
        f" && s.runs.every(r => r.connection === 'open') && {DRAWN}",
    )
    assert sorted(r["records"] for r in state["runs"]) == [0, 0, 3]
    expect()(ui.page.locator(f"{tid('economics-chart')} .plot")).to_have_count(1)
    assert axis_titles(ui, "economics-chart"), "the economics chart was not drawn"


def test_reload_mid_run_back_fills_the_charts(ui):
    page = ui.page
    open_page(ui)
    choose(ui, scenario="cstr_paper", algorithm="baseline", seed=3, pace=4)
    page.click(tid("start-button"))
    state = wait_state(ui, "s => s.view && Object.values(s.beliefPoints)[0] >= 6")
    run_id = state["view"]["id"]
    assert state["runs"][0]["status"] == "running"

    # The operator zooms the belief chart with the mouse; the zoom survives the cycles that arrive.
    drag = page.locator(f"{tid('belief-chart')} .nsewdrag").first
    box = drag.bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.05, box["y"] + box["height"] * 0.5)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.2, box["y"] + box["height"] * 0.5, steps=8)
    page.mouse.up()
    zoom_js = f"""() => document.querySelector('{tid("belief-chart")} .plot')._fullLayout.xaxis.range"""
    zoomed = page.evaluate(zoom_js)
    assert zoomed[1] - zoomed[0] < 20, zoomed  # the full axis is 0.5 .. 51.5
    now = ui.state()["beliefPoints"][str(run_id)]
    wait_state(ui, "(s, arg) => s.beliefPoints[arg[0]] >= arg[1] + 3", [run_id, now])
    assert page.evaluate(zoom_js) == pytest.approx(zoomed)
    before = ui.state()["beliefPoints"][str(run_id)]

    page.reload()
    # The page comes back to the same run (from ?run=) and back-fills from the snapshot ...
    after = wait_state(
        ui, "(s, arg) => s.view && s.view.id === arg[0] && s.beliefPoints[arg[0]] >= arg[1]", [run_id, before]
    )
    assert f"run={run_id}" in page.url
    points = after["beliefPoints"][str(run_id)]
    assert points >= before
    assert after["runs"][0]["snapshots"] == 1
    # ... and then keeps growing from the live stream.
    wait_state(ui, "(s, arg) => s.beliefPoints[arg[0]] > arg[1]", [run_id, points])
    # every record received is drawn (the chart catches up within a render)
    grown = wait_state(ui, "(s, arg) => s.runs[0].records === s.beliefPoints[arg[0]]", [run_id])
    assert grown["connection"] == "open"
    # the cycles that came live were drawn without a replot each, inside the axes, to the newest
    wait_state(ui, f"s => {DRAWN}")
    assert_charts_drawn_honestly(ui)
    # ... and hover on one of them: the readouts show that cycle's record
    point = page.evaluate("""() => {
        const fig = document.querySelector('[data-testid="inputs-chart"]');
        fig.scrollIntoView({block: 'center'});
        const gd = fig.querySelector('.plot'), fl = gd._fullLayout;
        const t = gd.data.find(t => t.name === 'applied' && (t.yaxis || 'y') === 'y');
        const j = t.x.length - 1, xa = fl.xaxis, ya = fl.yaxis, box = gd.getBoundingClientRect();
        return {cycle: t.x[j], x: box.left + xa._offset + xa.c2p(t.x[j]), y: box.top + ya._offset + ya.c2p(t.y[j])};
    }""")
    page.mouse.move(point["x"], point["y"])
    expect()(page.locator(tid("readouts"))).to_contain_text(f"cycle {point['cycle']} (under the mouse)")
    page.mouse.move(5, 5)
    ui.screenshot("03_reload_back_filled")
    expect()(page.locator(tid("toggle-button"))).to_have_text("Pause")
    page.click(tid("stop-button"))
    wait_state(ui, "s => s.runs[0].status === 'stopped'")


def test_api_errors_are_shown_in_words_next_to_the_control(ui):
    page = ui.page
    ui.guard.allow(HTTP_ERROR_LINE.format("422"))
    open_page(ui)
    choose(ui, scenario="cstr_paper", algorithm="baseline", seed=-1, pace=4)
    page.click(tid("start-button"))
    region = page.locator(tid("new-run-error"))
    expect()(region).to_contain_text("seed: Input should be greater than or equal to 0")
    expect()(region).to_contain_text("HTTP 422")
    assert region.get_attribute("aria-live") == "polite"
    expect()(page.locator(tid("seed-input"))).to_have_attribute("aria-invalid", "true")
    assert ui.state()["view"] is None
    ui.screenshot("04a_bad_seed_refused_in_words")

    # A run created paused: only start, step and stop apply; the toggle says Run.
    page.fill(tid("seed-input"), "1")
    page.click(tid("create-button"))
    wait_state(ui, "s => s.view && s.runs[0].status === 'created'")
    expect()(region).to_be_empty()
    assert ui.state()["controls"] == {"toggle": "start", "step": True, "stop": True}
    run_id = ui.state()["view"]["id"]
    # Step works from 'created': one cycle, then paused; the toggle then offers Resume.
    page.click(tid("step-button"))
    wait_state(ui, "s => s.runs[0].status === 'paused' && Object.values(s.beliefPoints)[0] === 1")
    expect()(page.locator(tid("toggle-button"))).to_have_text("Resume")
    expect()(page.locator(tid("control-error"))).to_be_empty()
    # A bad pace is refused with the field named.
    page.fill(tid("pace-change-input"), "0")
    page.click(tid("pace-apply-button"))
    expect()(page.locator(tid("pace-error"))).to_contain_text("pace: Input should be greater than or equal to 0.001")
    # A good one is confirmed and shown.
    page.fill(tid("pace-change-input"), "3")
    page.click(tid("pace-apply-button"))
    expect()(page.locator(tid("pace-error"))).to_contain_text(f"Pace set to 3 cycles/s for run #{run_id}")
    expect()(page.locator(tid("pace-now"))).to_contain_text("3 cycles/s set")
    page.click(tid("stop-button"))
    wait_state(ui, "s => s.runs[0].status === 'stopped'")
    ui.screenshot("04b_bad_pace_refused_in_words")


def test_reconnects_after_a_server_restart_and_back_fills(chromium, tmp_path):
    """The service dies (SIGKILL) mid-run and comes back on the same port: the page reconnects by
    itself with resume_from, gets what it missed, and goes on when the run is resumed."""
    srv = Server(tmp_path / "data").start()
    context, ui = new_ui(chromium, srv)
    # While the service is down Chromium logs each refused websocket attempt (and fetch) itself.
    ui.guard.allow(r"WebSocket connection to 'ws://127\.0\.0\.1:\d+/ws/.*' failed")
    ui.guard.allow(r"net::ERR_CONNECTION_REFUSED")
    try:
        page = ui.page
        open_page(ui)
        choose(ui, scenario="cstr_paper", algorithm="baseline", seed=4, pace=4)
        page.click(tid("start-button"))
        state = wait_state(ui, "s => s.view && Object.values(s.beliefPoints)[0] >= 5")
        run_id = state["view"]["id"]
        srv.kill()
        wait_state(ui, "s => s.connection === 'reconnecting' && s.stale", timeout=15_000)
        expect()(page.locator(tid("status-connection"))).to_have_attribute("data-state", "reconnecting")
        expect()(page.locator(tid("status-connection"))).to_contain_text("STREAM LOST")
        # Stale data is marked: the charts grey out with the time of the last data.
        expect()(page.locator(tid("stale-label"))).to_contain_text("Stale: no data since")
        assert page.locator(f"{tid('dashboard')}.stale").count() == 1
        expect()(page.locator(f'{tid("status-row")} [data-field="last-data"]')).to_be_visible()
        ui.screenshot("05a_stream_lost_stale")
        down = ui.state()["beliefPoints"][str(run_id)]

        srv = Server(tmp_path / "data", port=srv.port).start()
        # Back: the run was paused by the restart at its last committed cycle.
        state = wait_state(ui, "s => s.connection === 'open' && s.runs[0].status === 'paused'", timeout=30_000)
        assert state["runs"][0]["reconnects"] >= 1
        assert state["runs"][0]["snapshots"] == 1  # resumed from the last seq, not reloaded
        with httpx.Client(base_url=srv.url, timeout=10) as client:
            committed = client.get(f"/api/runs/{run_id}").json()["cycles"]
        state = wait_state(ui, "(s, arg) => s.beliefPoints[arg[0]] === arg[1] && !s.stale", [run_id, committed])
        assert committed >= down
        # After the reconnect the page says what changed.
        notice = page.locator(tid("notice"))
        expect()(notice).to_contain_text("Reconnected")
        expect()(notice).to_contain_text(f"run #{run_id} is now paused")
        assert page.locator(f"{tid('dashboard')}.stale").count() == 0
        expect()(page.locator(tid("toggle-button"))).to_have_text("Resume")
        page.click(tid("toggle-button"))
        wait_state(ui, "(s, arg) => s.beliefPoints[arg[0]] > arg[1]", [run_id, committed])
        wait_state(ui, "(s, arg) => s.runs[0].records === s.beliefPoints[arg[0]]", [run_id])
        ui.screenshot("05_reconnected_after_restart")
        page.click(tid("stop-button"))
        wait_state(ui, "s => s.runs[0].status === 'stopped'")
        ui.guard.check()
    finally:
        context.close()
        srv.stop()


def test_token_from_the_fragment_is_kept_and_sent(chromium, tmp_path):
    """With tokens configured, the page takes #token=... from the address, removes it from the address
    bar, keeps it in sessionStorage (a reload still works) and sends it on REST (the Authorization
    header) and websockets (their first message: never in a URL, which logs keep)."""
    token = "op-s3cret-0123456789abcdef"
    srv = Server(
        tmp_path / "data", env={"IDOPT_TOKENS": json.dumps({token: {"name": "ann", "role": "operator"}})}
    ).start()
    context, ui = new_ui(chromium, srv)
    try:
        page = ui.page
        sent = []
        page.on("request", lambda req: sent.append((req.url, req.headers.get("authorization"))))
        frames = []
        page.on("websocket", lambda ws: ws.on("framesent", lambda payload: frames.append(payload)))
        page.goto(f"{srv.url}/#token={token}")
        page.wait_for_function("() => document.body.dataset.ready === 'true'")
        assert "token" not in page.url and "#" not in page.url
        assert page.evaluate("sessionStorage.getItem('idopt.token')") == token
        expect()(page.locator(tid("alarm-connection"))).to_have_attribute("data-state", "open")
        page.reload()
        page.wait_for_function("() => document.body.dataset.ready === 'true'")
        choose(ui, scenario="cstr_paper", algorithm="baseline", seed=5, pace=None)
        page.click(tid("start-button"))
        wait_state(ui, "s => s.view && s.connection === 'open' && Object.values(s.beliefPoints)[0] >= 3")
        api_calls = [(u, a) for u, a in sent if "/api/" in u]
        assert api_calls and all(a == f"Bearer {token}" for _, a in api_calls), api_calls
        sockets = [u for u in ui.guard.urls if u.startswith("ws:")]
        assert sockets and not any(token in u for u in sockets), sockets
        auth = [json.loads(f) for f in frames if isinstance(f, str) and '"auth"' in f]
        assert auth and all(m == {"type": "auth", "token": token} for m in auth)
        assert token not in srv.log.read_text()  # not in any access log line
        ui.guard.check()
    finally:
        context.close()
        srv.stop()


def test_scenarios_that_need_the_reference_data_say_so(chromium, tmp_path):
    """A deployment without the reference data (the Docker demo without its mount): the as_coded
    scenarios are listed but cannot be picked, and say in words what they need."""
    srv = Server(tmp_path / "data", env={"IDOPT_REFERENCE_DIR": str(tmp_path / "no-reference")}).start()
    context, ui = new_ui(chromium, srv)
    try:
        open_page(ui)
        for name, case in (("cstr_as_coded", "cstr"), ("subsea_as_coded", "subsea")):
            option = ui.page.locator(f'#scenario option[value="{name}"]')
            expect()(option).to_have_text(f"{name} — {case}, as_coded (cannot run here: needs the reference data)")
            assert option.get_attribute("disabled") is not None
            assert "IDOPT_REFERENCE_DIR" in option.get_attribute("title")
        assert ui.page.locator('#scenario option[value="cstr_paper"]').get_attribute("disabled") is None
        assert ui.page.input_value("#scenario") == "cstr_paper"
        ui.guard.check()
    finally:
        context.close()
        srv.stop()


STREAM_SCRIPT = """async () => {
    // A stand-in for WebSocket, so the test decides what the "server" says and when it drops.
    const made = [];
    class FakeSocket {
        constructor(url) { this.url = url; made.push(this); setTimeout(() => this.onopen && this.onopen(), 0); }
        close() { this.closed = true; }
        send() {}
    }
    const real = window.WebSocket;
    window.WebSocket = FakeSocket;
    try {
        const { Stream } = await import('/static/stream.js');
        const got = [], states = [];
        const stream = new Stream('/ws/runs/99', {
            onSnapshot: (m) => got.push(['snapshot', m.seq]),
            onMessage: (m) => got.push([m.type, m.seq]),
            onState: (s) => states.push(s),
        }).open();
        const say = (ws, m) => ws.onmessage({ data: JSON.stringify(m) });
        const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
        // Wait for the n-th socket the stream opens (its backoff timer decides when), within a bound.
        const socket = async (n) => {
            for (const end = performance.now() + 20000; made.length < n; await sleep(10)) {
                if (performance.now() > end) throw new Error(`the stream never opened socket ${n}`);
            }
            return made[n - 1];
        };
        say(await socket(1), { type: 'hello', seq: 5 });
        say(made[0], { type: 'snapshot', seq: 5, run: {}, cycles: [], alarms: [] });
        say(made[0], { type: 'cycle', seq: 6 });
        say(made[0], { type: 'cycle', seq: 6 });          // a repeat: ignored
        made[0].onclose({ code: 4008, reason: 'too slow' }); // dropped: reconnect with resume_from=6
        say(await socket(2), { type: 'hello', seq: 9 });
        say(made[1], { type: 'status', seq: 7 });
        say(made[1], { type: 'cycle', seq: 9 });          // seq 8 is missing: a fresh snapshot instead
        say(await socket(3), { type: 'hello', seq: 9 });
        say(made[2], { type: 'snapshot', seq: 9, run: {}, cycles: [], alarms: [] });
        made[2].onclose({ code: 4404, reason: 'run 99 not found' }); // final: no more attempts
        await sleep(600);  // longer than the first backoff (250 ms): a retry would have opened by now
        return { urls: made.map((w) => w.url.replace(location.host, 'HOST')), got, states,
                 state: stream.state, lastSeq: stream.lastSeq };
    } finally {
        window.WebSocket = real;
    }
}"""


def test_stream_resumes_after_a_drop_and_reloads_on_a_gap(ui):
    open_page(ui)
    out = ui.page.evaluate(STREAM_SCRIPT)
    assert out["urls"] == ["ws://HOST/ws/runs/99", "ws://HOST/ws/runs/99?resume_from=6", "ws://HOST/ws/runs/99"]
    assert out["got"] == [["snapshot", 5], ["cycle", 6], ["status", 7], ["snapshot", 9]]
    assert "reconnecting" in out["states"] and out["state"] == "failed" and out["lastSeq"] == 9
