"""The operator page keeping up with a long run, in headless Chromium (Debian's /usr/bin/chromium).

A real ``idopt serve`` runs ``subsea_repairs`` (660 cycles, ECM) at 8 cycles per second while the
page watches it at 1366x768. Measured in the page:

* long tasks (the browser's PerformanceObserver 'longtask' entries: main-thread work over 50 ms),
  from the first cycle to the last: count, total, max;
* commit-to-screen per cycle message: from the service's commit (``committed_at`` in the message)
  to the first animation frame after every chart on screen has drawn it (the end of a drawing
  round that began after the message arrived; the frame it is painted in); p50, p95, max.
  Both clocks are this machine's.

    python benchmarks/page.py [--pace 8] [--scenario subsea_repairs] [--algorithm ecm] [--cycles N] [--profile]

  ``--profile`` also times, in the page, every Plotly call (per chart and call) and every animation
  frame callback, prints where the main thread's time went, and the Plotly calls each long task held.
  ``--trace`` records Chromium's timeline (devtools.timeline) and a V8 CPU profile of the page and
  prints the renderer main thread's tasks by CPU (thread) time, which a loaded machine does not
  inflate as it inflates their wall-clock time, its time by kind (script, style, layout, paint,
  GC) and the functions with the most self and total time; ``--plotly-src plotly.js`` serves that (unminified, same
  version) build in place of plotly.min.js so that the functions have their names.

* CPU seconds the browser's processes (renderer, GPU, browser) and the service used over the
  run, per cycle: the page's own cost, which a loaded machine does not inflate the way it inflates
  wall-clock task durations (both figures are printed with the machine's load average).

Targets (issue 17): no long task over 50 ms during the run, commit-to-screen p95 under 100 ms.
Wall-clock figures need a machine that is not busy with other work: the load average is printed.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import httpx
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.api.server import Server
from tests.browser.conftest import CHROMIUM_ARGS


def own_cpu_seconds(proc: psutil.Process) -> float:
    """user + system CPU seconds of one process (0 once it has ended)."""
    try:
        t = proc.cpu_times()
    except psutil.NoSuchProcess:
        return 0.0
    return t.user + t.system


def tree_cpu_seconds(root: psutil.Process) -> float:
    """CPU seconds of a process and its descendants alive now, each counted once."""
    return sum(own_cpu_seconds(p) for p in [root, *root.children(recursive=True)])


def chromium_processes() -> list[psutil.Process]:
    """This script's Chromium processes (browser, renderer, GPU, ...), not other users' browsers."""
    return [p for p in psutil.Process().children(recursive=True) if "chrom" in p.name()]


LONGTASKS = """() => {
    window.__longtasks = [];
    new PerformanceObserver((list) => {
        for (const e of list.getEntries()) window.__longtasks.push({start: e.startTime, duration: e.duration});
    }).observe({type: 'longtask', buffered: false});
}"""


PROFILE = """() => {
    // Wall-clock time of each Plotly call per chart and call (until it has drawn: Plotly.animate
    // draws in the microtasks after it returns), and of each animation-frame callback (the page's
    // frame, without the microtasks after it).
    const calls = window.__plotlyCalls = {};
    const spans = window.__plotlySpans = [];  // [start, ms, 'chart call'], to match with long tasks
    const frames = window.__frames = [];
    for (const name of ['newPlot', 'react', 'extendTraces', 'redraw', 'relayout', 'restyle', 'update', 'animate']) {
        const orig = window.Plotly[name];
        window.Plotly[name] = function (gd, ...rest) {
            const t0 = performance.now();
            const fig = gd.closest && gd.closest('figure');
            const key = `${fig ? fig.dataset.testid : '?'} ${name}`;
            const record = () => {
                const ms = performance.now() - t0;
                (calls[key] = calls[key] || []).push(ms);
                spans.push([t0, ms, key]);
            };
            // animate draws in the microtasks after the call: its traces are drawn in the
            // microtask that emits plotly_transitioning, so a microtask queued then ends it
            if (name === 'animate') {
                const drawing = () => { gd.removeListener('plotly_transitioning', drawing); queueMicrotask(record); };
                gd.on('plotly_transitioning', drawing);
            }
            const out = orig.call(this, gd, ...rest);
            if (name !== 'animate') record();
            return out;
        };
    }
    // Full replots as Plotly runs them (_doPlot emits plotly_beforeplot): a replot whose automargin
    // moves a margin runs _doPlot twice.
    const passes = window.__doPlot = {};
    for (const fig of document.querySelectorAll('figure.chart')) {
        const gd = fig.querySelector('.plot'), key = fig.dataset.testid;
        if (gd && gd.on) gd.on('plotly_beforeplot', () => { passes[key] = (passes[key] || 0) + 1; });
    }
    const raf = window.requestAnimationFrame.bind(window);
    window.requestAnimationFrame = (cb) => raf((ts) => {
        const t0 = performance.now();
        cb(ts);
        frames.push(performance.now() - t0);
    });
}"""


#: the names of a main-thread task in Chromium's trace ("toplevel" category)
TASKS = ("RunTask", "ThreadControllerImpl::RunTask")


def main_thread_events(trace: dict) -> list[dict]:
    """The complete ('X') timeline events of the busiest renderer main thread, in order."""
    names = {
        (e["pid"], e["tid"])
        for e in trace["traceEvents"]
        if e.get("ph") == "M" and e.get("name") == "thread_name" and e["args"].get("name") == "CrRendererMain"
    }
    by_thread: dict[tuple[int, int], list[dict]] = {}
    for e in trace["traceEvents"]:
        if e.get("ph") == "X" and (e["pid"], e["tid"]) in names and "dur" in e:
            by_thread.setdefault((e["pid"], e["tid"]), []).append(e)
    events = max(by_thread.values(), key=lambda ev: sum(e["dur"] for e in ev if e["name"] in TASKS))
    events.sort(key=lambda e: (e["ts"], -e["dur"]))
    return events


def main_thread_time(events: list[dict]) -> dict[str, float]:
    """Exclusive time (ms) per timeline event name (of ``main_thread_events``)."""
    out: dict[str, float] = {}
    stack: list[dict] = []
    for e in events:
        while stack and stack[-1]["ts"] + stack[-1]["dur"] <= e["ts"]:
            stack.pop()
        if stack:
            out[stack[-1]["name"]] = out.get(stack[-1]["name"], 0.0) - e["dur"] / 1000
        out[e["name"]] = out.get(e["name"], 0.0) + e["dur"] / 1000
        stack.append(e)
    return out


def profile_times(profile: dict) -> tuple[dict[str, float], dict[str, float]]:
    """Self and total (self and callees) time (ms) per function (name file:line) of a V8 CPU profile."""

    def name(f: dict) -> str:
        return f"{f['functionName'] or '(anonymous)'} {f['url'].rsplit('/', 1)[-1]}:{f['lineNumber'] + 1}"

    names = {n["id"]: name(n["callFrame"]) for n in profile["nodes"]}
    parent = {c: n["id"] for n in profile["nodes"] for c in n.get("children", [])}
    own: dict[str, float] = {}
    total: dict[str, float] = {}
    for node, dt in zip(profile["samples"], profile["timeDeltas"], strict=True):
        own[names[node]] = own.get(names[node], 0.0) + dt / 1000
        seen = set()
        while node is not None:
            if names[node] not in seen:
                seen.add(names[node])
                total[names[node]] = total.get(names[node], 0.0) + dt / 1000
            node = parent.get(node)
    return own, total


def summary(ms: list[float]) -> str:
    """count, total, p50, p95, max of durations in ms."""
    d = sorted(ms)
    q = (lambda f: d[min(len(d) - 1, int(f * len(d)))]) if d else (lambda f: 0.0)
    return f"{len(d):5d} calls, total {sum(d):8.0f} ms, p50 {q(0.5):6.1f}, p95 {q(0.95):6.1f}, max {q(1.0):6.1f} ms"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="subsea_repairs")
    ap.add_argument("--algorithm", default="ecm")
    ap.add_argument("--pace", type=float, default=8.0)
    ap.add_argument("--cycles", type=int, default=None, help="stop after this many cycles (default: the run's)")
    ap.add_argument("--width", type=int, default=1366)
    ap.add_argument("--height", type=int, default=768)
    ap.add_argument("--profile", action="store_true", help="time each Plotly call and animation frame")
    ap.add_argument("--trace", action="store_true", help="main-thread time by kind and function (Chromium)")
    ap.add_argument("--plotly-src", type=Path, help="with --trace: an unminified plotly.js of the same version")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        srv = Server(Path(tmp) / "data").start()
        try:
            with httpx.Client(base_url=srv.url, timeout=60) as client, sync_playwright() as pw:
                run = client.post(
                    "/api/runs", json={"scenario": args.scenario, "algorithm": args.algorithm, "pace": args.pace}
                ).json()
                horizon = args.cycles or run["horizon"]
                browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS, headless=True)
                page = browser.new_page(viewport={"width": args.width, "height": args.height})
                errors: list[str] = []
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                if args.plotly_src:
                    src = args.plotly_src.read_bytes()
                    page.route("**/vendor/plotly.min.js", lambda r: r.fulfill(body=src, content_type="text/javascript"))
                page.goto(f"{srv.url}/?run={run['id']}")
                page.wait_for_function("() => document.body.dataset.ready === 'true'", timeout=60_000)
                page.wait_for_function("() => window.idoptPage.state().connection === 'open'", timeout=60_000)
                # the page's first drawing (the charts of the run's snapshot) is over before the run
                # starts: the figures are the run's, from the first cycle to the last
                page.wait_for_function(
                    "() => window.idoptPage.state().charts.every(c => c.created && !(c.dirty && c.onScreen))",
                    timeout=60_000,
                )
                page.evaluate(LONGTASKS)
                if args.profile:
                    page.evaluate(PROFILE)
                browsers = chromium_processes()
                server = psutil.Process(srv.proc.pid)
                cpu0 = {p.pid: own_cpu_seconds(p) for p in browsers}, tree_cpu_seconds(server)
                if args.trace:
                    cdp = page.context.new_cdp_session(page)
                    cdp.send("Profiler.enable")
                    cdp.send("Profiler.setSamplingInterval", {"interval": 1000})
                    cdp.send("Profiler.start")
                    trace_file = Path(tmp) / "trace.json"
                    browser.start_tracing(page=page, path=str(trace_file), categories=["devtools.timeline", "toplevel"])
                load0 = psutil.getloadavg()[0]
                run_started = page.evaluate("performance.now()")
                started = time.monotonic()
                assert client.post(f"/api/runs/{run['id']}/start").status_code == 200
                page.wait_for_function(
                    "(n) => { const s = window.idoptPage.state(); return s.runs[0].records >= n"
                    " && s.beliefPoints[s.runs[0].id] >= n; }",
                    arg=horizon,
                    timeout=(horizon / args.pace * 4 + 120) * 1000,
                )
                wall = time.monotonic() - started
                # a process that ended during the run takes its CPU time with it: counted as 0
                browser_cpu = sum(max(0.0, own_cpu_seconds(p) - cpu0[0][p.pid]) for p in browsers)
                server_cpu = tree_cpu_seconds(server) - cpu0[1]
                load1 = psutil.getloadavg()[0]
                if args.trace:
                    cpu_profile = cdp.send("Profiler.stop")["profile"]
                    browser.stop_tracing()
                    events = main_thread_events(json.loads(trace_file.read_text()))
                client.post(f"/api/runs/{run['id']}/stop")
                page.wait_for_timeout(500)
                tasks = page.evaluate("window.__longtasks")
                timings = page.evaluate("window.idoptPage.timings()")
                state = page.evaluate("window.idoptPage.state()")
                profiled = "[window.__plotlyCalls, window.__frames, window.__plotlySpans, window.__doPlot]"
                profile = page.evaluate(profiled) if args.profile else None
                browser.close()
        finally:
            srv.stop()
    durations = sorted(t["duration"] for t in tasks)
    print(
        f"{args.scenario} {args.algorithm}: {horizon} cycles at {args.pace} cycles/s requested, "
        f"{horizon / wall:.2f} cycles/s reached, {wall:.1f} s, page {args.width}x{args.height}"
    )
    print(
        f"long tasks (> 50 ms): {len(durations)}, total {sum(durations):.0f} ms, "
        f"max {max(durations, default=0):.0f} ms, durations {[round(d) for d in durations][-10:]}"
    )
    c2s = timings["commitToScreen"]
    print(
        f"commit-to-screen over {timings['n']} cycles: p50 {c2s['p50']:.1f} ms, p95 {c2s['p95']:.1f} ms, "
        f"max {c2s['max']:.1f} ms (commit-to-receipt p50 {timings['commitToReceipt']['p50']:.1f} ms)"
    )
    print(
        f"belief chart: {state['beliefPoints']} records drawn as {state['beliefPlotted']} points; "
        f"{state['renders']} frames drawn; on screen: {[c['chart'] for c in state['charts'] if c['onScreen']]}"
    )
    print(
        f"CPU: Chromium {browser_cpu:.1f} s ({1000 * browser_cpu / horizon:.1f} ms a cycle, "
        f"{100 * browser_cpu / wall:.0f} % of one core), service {server_cpu:.1f} s; "
        f"load average {load0:.1f} at the start, {load1:.1f} at the end ({psutil.cpu_count()} cores)"
    )
    if profile:
        calls, frames, spans, passes = profile
        print(f"animation frames: {summary(frames)}; full replots (_doPlot passes) per chart: {passes}")
        for key in sorted(calls, key=lambda k: -sum(calls[k])):
            print(f"  {key:32s} {summary(calls[key])}")
        # what each long task held: the Plotly calls that overlap it
        for t in tasks:
            end = t["start"] + t["duration"]
            held = [f"{k} {ms:.0f} ms" for st, ms, k in spans if st < end and st + ms > t["start"]]
            into = (t["start"] - run_started) / 1000
            print(f"  long task {t['duration']:.0f} ms, {into:.1f} s into the run: {held or 'no Plotly call'}")
    if args.trace:
        # A task's wall-clock duration includes the time the machine gave the other processes; its
        # thread time (tdur, CPU) does not: on a loaded machine the second is the page's own cost.
        tasks_cpu = sorted(e.get("tdur", 0) / 1000 for e in events if e["name"] in TASKS) or [0.0]
        over = [t for t in tasks_cpu if t > 50]
        print(
            f"main-thread tasks by CPU time (trace tdur): {len(tasks_cpu)}, over 50 ms: {len(over)}, "
            f"p50 {tasks_cpu[len(tasks_cpu) // 2]:.1f} ms, p99 {tasks_cpu[int(0.99 * len(tasks_cpu))]:.1f} ms, "
            f"max {tasks_cpu[-1]:.1f} ms, top {[round(t) for t in tasks_cpu[-8:]]}"
        )
        timeline = main_thread_time(events)
        busy = sum(v for k, v in timeline.items())
        print(f"renderer main thread: {busy:.0f} ms in timeline events over {wall:.0f} s; exclusive time by event:")
        for name, ms in sorted(timeline.items(), key=lambda kv: -kv[1])[:14]:
            print(f"  {name:28s} {ms:9.0f} ms {100 * ms / busy:5.1f} %")
        own, total = profile_times(cpu_profile)
        busy = sum(ms for name, ms in own.items() if not name.startswith("(idle)"))
        for title, times, n in (("self", own, 25), ("total (with callees)", total, 45)):
            print(f"V8 CPU profile: {busy:.0f} ms busy; {title} time by function:")
            for name, ms in sorted(times.items(), key=lambda kv: -kv[1])[:n]:
                print(f"  {name[:70]:70s} {ms:8.0f} ms {100 * ms / busy:5.1f} %")
    print(
        json.dumps(
            {
                "long_tasks": len(durations),
                "long_task_max_ms": max(durations, default=0),
                "commit_to_screen_p95_ms": c2s["p95"],
                "js_errors": errors,
            }
        )
    )
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
