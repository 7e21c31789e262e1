"""The ``idopt`` command: run, replay and validate scenarios, serve the dashboard, serve a simulated
plant over OPC UA."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.text import Text

from idopt.controller.policies import ALGORITHMS
from idopt.engine import CycleRecord, Run, RunError, RunResult
from idopt.engine.output import write_result
from idopt.errors import InvalidInput, SolverFailure
from idopt.estimator import CovarianceError
from idopt.files import in_reference_notation
from idopt.plant import PlantFailure, RecordedCycle, ReplayError
from idopt.plant.recorded import read_observations, write_observations
from idopt.scenario import ScenarioError, load_scenario
from idopt.scenario.loader import parse_assignment, reference_dir, resolved_dict
from idopt.simulator.noise import RecordedNoiseError

#: errors that are the user's input, reported in one line each with exit code 2
INPUT_ERRORS = (ScenarioError, InvalidInput, ReplayError, RecordedNoiseError, CovarianceError)

err = Console(stderr=True)


def _progress(total: int) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[state]}"),
        TimeElapsedColumn(),
        console=err,
        disable=not err.is_terminal,
        transient=False,
    )


def _step_all(run: Run, label: str) -> RunResult:
    with _progress(run.horizon) as bar:
        task = bar.add_task(label, total=run.horizon, state="")

        def tick(rec: CycleRecord) -> None:
            bar.update(task, advance=1, state=f"{rec.identified or rec.plant_state.value}")

        return run.run(progress=tick)


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def print_summary(result: RunResult, console: Console) -> None:
    s = result.summary
    table = Table(title=f"{result.scenario}: {result.algorithm} ({result.method}, seed {result.seed})")
    for col in ("true state", "cycles", "most identified", "correct", "first correct", "held from"):
        table.add_column(col)
    for ph in s.phases:
        frac = ph.fraction_correct
        table.add_row(
            ph.state,
            f"{ph.start}-{ph.end}",
            _fmt(ph.most_identified),
            "-" if frac is None else f"{frac:.0%}",
            _fmt(ph.first_correct_cycle),
            _fmt(ph.held_from_cycle),
        )
    console.print(table)
    unit = s.objective_unit
    lines = [
        f"operating cycles {s.operating_cycles} of {s.cycles}",
        f"economic loss vs plant optimum: mean {_fmt(s.mean_economic_gap)} {unit}/cycle, "
        f"total {_fmt(s.total_economic_gap)} {unit}",
    ]
    if s.total_production is not None:
        lines.append(f"total production {_fmt(s.total_production, 6)} {s.production_unit}")
    lines.append(
        f"shutdown cycle {_fmt(result.shutdown_cycle)}; solver failures {s.solver_failures}; "
        f"alarms raised {s.alarms_raised or 0}"
    )
    for line in lines:
        console.print(line)


def _overrides(args) -> list[tuple[str, object]]:
    return [parse_assignment(text) for text in args.set or []]


def _load(args):
    return load_scenario(args.scenario, _overrides(args))


def cmd_run(args) -> int:
    scenario = _load(args)
    run = Run(scenario, algorithm=args.algorithm, seed=args.seed, noise_file=args.noise, cycles=args.cycles)
    result = _step_all(run, f"{scenario.name} {run.algorithm.value}")
    return _finish(args, run, result)


def cmd_replay(args) -> int:
    scenario = _load(args)
    from idopt.cases import get_case_class

    case = get_case_class(scenario.case).from_parameters(scenario.plant)
    observations = read_observations(args.observations, case)
    run = Run(scenario, algorithm=args.algorithm, observations=observations, cycles=args.cycles)
    result = _step_all(run, f"replay {scenario.name} {run.algorithm.value}")
    result = result.model_copy(update={"observations": str(args.observations)})
    return _finish(args, run, result)


def resolved_run_scenario(run: Run) -> dict:
    """The scenario exactly as run: every field explicit, with the command line's algorithm, seed,
    horizon and noise file; ``idopt run`` of it repeats the run."""
    data = resolved_dict(run.scenario)
    data.update(algorithm=run.algorithm.value, seed=run.seed, cycles=run.horizon)
    if run.noise_source is not None:
        data["noise"]["recorded"] = str(Path(run.noise_source).resolve())
    return in_reference_notation(data, reference_dir())


def _finish(args, run: Run, result: RunResult) -> int:
    if args.out:
        result = result.model_copy(update={"resolved_scenario": resolved_run_scenario(run)})
        write_result(args.out, result, drop_timings=args.no_timings)
    if getattr(args, "observations_out", None):
        cycles = [RecordedCycle(obs, label) for obs, label in run.observations_log]
        write_observations(args.observations_out, run.case, cycles)
    if not args.quiet:
        print_summary(result, Console())
    return 0


def cmd_validate(args) -> int:
    scenario = _load(args)
    if args.show:
        import yaml

        Console().print(yaml.safe_dump(resolved_dict(scenario), sort_keys=False))
    Console().print(
        f"OK {scenario.name}: case {scenario.case}, method {scenario.method.value}, "
        f"{scenario.cycles} cycles, algorithm {scenario.algorithm.value}"
    )
    return 0


def _seeds(text: str) -> list[int]:
    """``10`` = seeds 1..10; ``3-7`` = seeds 3..7; ``1,4,9`` = those."""
    if "," in text:
        return [int(v) for v in text.split(",")]
    if "-" in text:
        first, last = (int(v) for v in text.split("-"))
        return list(range(first, last + 1))
    return list(range(1, int(text) + 1))


def cmd_study(args) -> int:
    import time

    from idopt.study import Study, Sweep, markdown_table, per_seed_table, sweep_folder, write_outputs

    algorithms = [a.strip() for a in args.algorithms.split(",")]
    bad = [a for a in algorithms if a not in ALGORITHMS]
    if bad:
        raise RunError(f"--algorithms: unknown {bad}; expected some of {list(ALGORITHMS)}")
    try:
        seeds = _seeds(args.seeds)
        sweep = Sweep.parse(args.sweep) if args.sweep else None
    except ValueError as exc:
        raise RunError(str(exc)) from None
    study = Study(
        args.scenario, algorithms, seeds, args.out, sweep=sweep, settle=args.settle, overrides=_overrides(args)
    )
    tasks = study.tasks()
    started = time.perf_counter()
    with _progress(len(tasks)) as bar:
        job = bar.add_task(f"study {study.name}", total=len(tasks), state="")

        reused_runs = []

        def tick(row: dict, reused: bool) -> None:
            reused_runs.append(reused)
            bar.update(job, advance=1, state=f"{row['group']} seed {row['seed']}{' (stored)' if reused else ''}")

        if args.rescore:
            try:
                rows = study.stored_rows()
            except FileNotFoundError as exc:
                raise RunError(f"--rescore: {exc}") from None
            for row in rows:
                tick(row, True)
        else:
            rows = study.run(workers=args.workers, scheduler=args.scheduler, progress=tick)
    elapsed = time.perf_counter() - started
    command = _command_line(args)
    summary = write_outputs(study.out_dir, f"Study of {study.name}", command, rows, args.plotly_js)
    if sweep is not None:  # the same report for each value, beside the combined one
        for value in sweep.values:
            subset = [r for r in rows if r["sweep_value"] == value or not study.swept(r["algorithm"])]
            write_outputs(
                study.out_dir / sweep_folder(sweep.path, value),
                f"Study of {study.name}, {sweep.path} = {value}",
                command,
                subset,
            )
    metrics = [m.strip() for m in args.metrics.split(",")] if args.metrics else None
    Console().print(markdown_table(summary, metrics), markup=False, highlight=False, soft_wrap=True)
    if args.per_seed:
        Console().print(per_seed_table(rows, metrics), markup=False, highlight=False, soft_wrap=True)
    stored = sum(reused_runs)
    Console().print(
        f"{len(rows)} runs ({len(rows) - stored} run now, {stored} already stored) in {elapsed:.1f} s "
        f"wall-clock with {args.workers} workers; report: {study.out_dir / 'report.html'}"
    )
    return 0


def cmd_ablate(args) -> int:
    """as_coded -> paper one decision point at a time (study/ablation.py)."""
    import time

    from idopt.study.ablation import Ablation
    from idopt.study.ablation_report import write_ablation

    algorithms = [a.strip() for a in args.algorithms.split(",")]
    bad = [a for a in algorithms if a not in ALGORITHMS]
    if bad:
        raise RunError(f"--algorithms: unknown {bad}; expected some of {list(ALGORITHMS)}")
    try:
        seeds = _seeds(args.seeds)
        ablation = Ablation(
            args.case, algorithms, seeds, args.out, recorded=not args.no_recorded, overrides=tuple(_overrides(args))
        )
    except ValueError as exc:
        raise RunError(str(exc)) from None
    tasks = ablation.tasks()
    started = time.perf_counter()
    with _progress(len(tasks)) as bar:
        job = bar.add_task(f"ablation {args.case}", total=len(tasks), state="")

        def tick(row: dict, reused: bool) -> None:
            bar.update(job, advance=1, state=f"{row['group']} seed {row['seed']}{' (stored)' if reused else ''}")

        rows = ablation.run(workers=args.workers, scheduler=args.scheduler, progress=tick)
    elapsed = time.perf_counter() - started
    command = _command_line(args)
    md = write_ablation(ablation.out_dir, rows, ablation.describe(), command, elapsed)
    Console().print(md, markup=False, highlight=False, soft_wrap=True)
    Console().print(
        f"{len(rows)} runs in {elapsed:.1f} s wall-clock with {args.workers} workers; "
        f"tables: {ablation.out_dir / 'ablation.md'}"
    )
    return 0


def cmd_evidence(args) -> int:
    """Every study behind docs/results.md (study/evidence.py), resumable."""
    from idopt.study.evidence import JOBS, run_pipeline

    only = [j.strip() for j in args.only.split(",")] if args.only else None
    unknown = [j for j in only or [] if j not in {job.name for job in JOBS}]
    if unknown:
        raise RunError(f"--only: unknown jobs {unknown}; expected some of {[j.name for j in JOBS]}")
    scheduler = None
    cluster = None
    if args.dask:
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=args.dask, threads_per_worker=1, processes=True, dashboard_address=None)
        scheduler = Client(cluster)
    try:

        def tick(job: str, row: dict, reused: bool) -> None:
            if not reused and err.is_terminal:
                err.print(f"{job}: {row['group']} seed {row['seed']}", highlight=False)

        timings = run_pipeline(
            args.out,
            seeds=args.seeds,
            headline_seeds=args.headline_seeds,
            sensitivity_seeds=args.sensitivity_seeds,
            workers=args.workers,
            scheduler=scheduler,
            cycles=args.cycles,
            only=only,
            progress=tick,
        )
    finally:
        if scheduler is not None:
            scheduler.close()
        if cluster is not None:
            cluster.close()
    for t in timings:
        Console().print(
            f"{t['job']}: {t['runs']} runs ({t['run_now']} run now), {t['seconds']} s, workers {t['workers']}",
            highlight=False,
        )
    return 0


def cmd_results(args) -> int:
    """docs/results.md from the stored outputs of ``idopt evidence``."""
    from idopt.study.results import write_results

    path = write_results(Path(args.evidence), Path(args.docs), png=not args.no_png)
    Console().print(f"wrote {path}")
    return 0


def cmd_score(args) -> int:
    """The metrics of stored run files, as a study computes them: each run's own, and the
    common-window economics across the given runs of the same scenario and seed."""
    import json
    import math

    from idopt.engine.output import read_result
    from idopt.study.metrics import run_metrics, with_common_window
    from idopt.study.runner import compact_trajectory

    scored: list[dict[str, Any]] = []
    for path in args.runs:
        try:
            result = read_result(path)
        except (OSError, ValueError) as exc:
            raise RunError(f"{path}: not a run file ({exc.__class__.__name__}: {str(exc).splitlines()[0]})") from None
        scored.append(
            {
                "file": str(path),
                "scenario": result.scenario,
                "algorithm": result.algorithm,
                "seed": result.seed,
                "metrics": run_metrics(result, args.settle),
                "trajectory": compact_trajectory(result),
            }
        )
    # a study's common window is over the runs of one scenario at one seed; the files keep their order
    windowed: dict[int, dict[str, Any]] = {}
    for scenario in dict.fromkeys(r["scenario"] for r in scored):
        same = [i for i, r in enumerate(scored) if r["scenario"] == scenario]
        windowed.update(zip(same, with_common_window([scored[i] for i in same]), strict=True))
    rows = [{k: v for k, v in windowed[i].items() if k != "trajectory"} for i in range(len(scored))]
    if args.json:
        Console().print_json(
            json.dumps(
                [
                    {
                        **r,
                        "metrics": {
                            k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r["metrics"].items()
                        },
                    }
                    for r in rows
                ]
            )
        )
        return 0
    names = sorted({k for r in rows for k in r["metrics"]})
    # one column per run, one row per metric: a run has ~20 metrics, a comparison a few runs
    table = Table(title="Metrics of stored runs")
    table.add_column("file")
    for r in rows:
        table.add_column(r["file"], overflow="fold")
    table.add_row("algorithm", *[r["algorithm"] for r in rows])
    table.add_row("seed", *[str(r["seed"]) for r in rows])
    for m in names:
        table.add_row(m, *[_fmt(r["metrics"].get(m)) for r in rows])
    Console().print(table)
    return 0


def cmd_claims(args) -> int:
    """Every claim of the paper checked on both methods; writes the claims document."""

    from idopt.study.claims_run import run_suite, studies

    try:
        seeds = _seeds(args.seeds)
    except ValueError as exc:
        raise RunError(f"--seeds: {exc}") from None
    out, doc = Path(args.out), Path(args.doc)
    total = sum(len(s.tasks()) for _, _, s in studies(seeds, out))
    command = _command_line(args)
    with _progress(total) as bar:
        job = bar.add_task("claims", total=total, state="")

        def tick(row: dict, reused: bool) -> None:
            bar.update(
                job,
                advance=1,
                state=f"{row['scenario']} {row['group']} seed {row['seed']}{' (stored)' if reused else ''}",
            )

        findings = run_suite(seeds, out, doc, command, workers=args.workers, progress=tick)
    table = Table(title=f"The paper's claims ({doc})")
    for col in ("claim", "verdict"):
        table.add_column(col)
    for f in findings:
        table.add_row(f.claim.key, f.verdict)
    Console().print(table)
    return 0


def cmd_serve(args) -> int:
    from idopt.api.main import serve

    if args.plant_server:  # the setting the service reads (IDOPT_PLANT_SERVER)
        os.environ["IDOPT_PLANT_SERVER"] = args.plant_server
    return serve(host=args.host, port=args.port)


def cmd_token(args) -> int:
    """Named tokens of the service's database (the IDOPT_* settings say which)."""
    from idopt.api.config import Role, ServiceSettings
    from idopt.api.db import Database
    from idopt.api.services.tokens import TokenService
    from idopt.errors import Conflict, InvalidInput, NotFound
    from idopt.settings import get_settings

    settings = get_settings(ServiceSettings)
    if settings.database_url is None:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
    db = Database(settings.url)
    try:
        tokens = TokenService(db, settings)
        try:
            if args.token_command == "create":
                token = tokens.create(args.name, Role[args.role])
                err.print(f"token {args.name!r} ({args.role}) made; it is shown once, here (only its hash is kept):")
                print(token)
            elif args.token_command == "revoke":
                row = tokens.revoke(args.name)
                err.print(f"token {row.name!r} revoked; requests with it are refused from now on")
            else:
                table = Table(title="tokens")
                for col in ("name", "role", "created", "revoked"):
                    table.add_column(col)
                for row in tokens.list():
                    table.add_row(
                        row.name,
                        row.role,
                        f"{row.created_at:%Y-%m-%d %H:%M}",
                        "-" if row.revoked_at is None else f"{row.revoked_at:%Y-%m-%d %H:%M}",
                    )
                Console().print(table)
        except (Conflict, InvalidInput, NotFound) as exc:
            err.print(Text("error: ", style="red") + Text(str(exc)))
            return 2
    finally:
        db.dispose()
    return 0


def _server_security(args):
    """Basic256Sha256 from ``--security DIR`` (the server's pair made there if absent)."""
    from idopt.plant.opcua import ServerSecurity
    from idopt.plant.opcua.certificates import make_certificate

    if args.security is None:
        if args.user:
            raise RunError("--user needs --security DIR (a password is never sent without encryption)")
        return None
    folder = Path(args.security)
    cert, key = folder / "server.der", folder / "server.pem"
    if not (cert.is_file() and key.is_file()):
        make_certificate(folder, "server", "urn:idopt:plant-server", server=True)
        err.print(f"made the server certificate {cert} and its key {key}")
    trusted = folder / "trusted"
    trusted.mkdir(parents=True, exist_ok=True)
    users = {}
    if args.user:
        password = os.environ.get("IDOPT_PLANT_SERVER_PASSWORD")
        if not password:
            raise RunError("--user needs its password in the environment variable IDOPT_PLANT_SERVER_PASSWORD")
        users[args.user] = password
    return ServerSecurity(cert, key, (trusted,), users)


def cmd_plant_server(args) -> int:
    """Serve a scenario's simulated plant over OPC UA until interrupted."""
    import asyncio
    import json

    from idopt.cases import get_case_class
    from idopt.plant.opcua import PlantServer, standard_node_map

    scenario = _load(args)
    security = _server_security(args)
    server = PlantServer.from_scenario(
        scenario,
        seed=args.seed,
        noise_file=args.noise,
        endpoint=args.endpoint,
        settle=args.settle,
        period=args.period or None,
        security=security,
    )
    if args.node_map:
        case = get_case_class(scenario.case).from_parameters(scenario.plant)
        Path(args.node_map).write_text(json.dumps(standard_node_map(case).model_dump(exclude_none=True), indent=2))

    async def serve() -> None:
        async with server:
            err.print(
                f"plant {scenario.name} (seed {server.info['Seed']}) at {args.endpoint}: a steady state "
                f"{args.settle:g} s after each setpoint write"
                + (f" and every {args.period:g} s" if args.period else "")
                + ("; Basic256Sha256 SignAndEncrypt" if security else "; no security")
                + ". Ctrl-C stops it."
            )
            await asyncio.Event().wait()

    asyncio.run(serve())
    return 0


def cmd_certificate(args) -> int:
    """A self-signed OPC UA application certificate and its key."""
    from idopt.plant.opcua.certificates import make_certificate

    cert, key = make_certificate(Path(args.folder), args.name, args.uri, server=args.server, days=args.days)
    Console().print(f"certificate {cert} and key {key} for {args.uri}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="idopt", description=__doc__)
    p.add_argument("-v", "--verbose", action="store_true", help="log solver details")
    sub = p.add_subparsers(dest="command", required=True)

    def settable(sp):
        sp.add_argument(
            "--set",
            action="append",
            metavar="FIELD=VALUE",
            help="set a scenario field before validation (repeatable; dotted names as in --sweep, "
            "YAML values), e.g. --set jsdr.alpha=0.95",
        )

    def common(sp, needs_out=True):
        sp.add_argument("scenario", help="scenario file, or the name of one in scenarios/")
        settable(sp)
        sp.add_argument("--algorithm", choices=ALGORITHMS, help="default: the scenario's")
        sp.add_argument("--cycles", type=int, help="horizon (default: the scenario's)")
        if needs_out:
            sp.add_argument("--out", help="write the run as JSON")
            sp.add_argument(
                "--no-timings",
                action="store_true",
                help="write null for wall-clock seconds (byte-identical files per seed)",
            )
            sp.add_argument("--quiet", action="store_true", help="no summary table")

    r = sub.add_parser("run", help="simulate the plant and run an algorithm")
    common(r)
    r.add_argument("--seed", type=int, help="default: the scenario's")
    r.add_argument("--noise", help="recorded standard normals (reference/noise format)")
    r.add_argument("--observations-out", help="also write the observations as a replay CSV")
    r.set_defaults(func=cmd_run)

    rp = sub.add_parser("replay", help="run an algorithm on recorded observations (advisory)")
    common(rp)
    rp.add_argument("--observations", required=True, help="CSV: cycle, u:*, y:*, dydu:*:*, d:*, label")
    rp.set_defaults(func=cmd_replay)

    v = sub.add_parser("validate", help="check a scenario")
    v.add_argument("scenario")
    v.add_argument("--show", action="store_true", help="print the resolved scenario (presets made explicit)")
    settable(v)
    v.set_defaults(func=cmd_validate)

    sc = sub.add_parser(
        "score",
        help="the metrics of stored run files (idopt run --out); with several runs of a seed, "
        "also their common-window economics",
    )
    sc.add_argument("runs", nargs="+", help="run files")
    sc.add_argument("--settle", type=int, default=20, help="cycles excluded from the late identification fraction")
    sc.add_argument("--json", action="store_true", help="print JSON instead of a table")
    sc.set_defaults(func=cmd_score)

    st = sub.add_parser("study", help="Monte Carlo study of the algorithms over seeds")
    st.add_argument("scenario")
    st.add_argument("--algorithms", default="baseline,ecm,jsdr", help="comma-separated")
    st.add_argument("--seeds", default="10", help="N (seeds 1..N), A-B, or a comma list")
    st.add_argument("--workers", type=int, default=max(1, os.cpu_count() or 1), help="local processes")
    st.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786): run on the cluster")
    st.add_argument("--out", default="out/study", help="results folder (resumes what is stored there)")
    st.add_argument("--sweep", help="PATH=V1,V2,...: vary one scenario field, e.g. jsdr.divergence_weight=0.5,1,2")
    settable(st)
    st.add_argument("--settle", type=int, default=20, help="cycles excluded from the late identification fraction")
    st.add_argument("--metrics", help="comma-separated metrics for the printed table (default: all)")
    st.add_argument("--per-seed", action="store_true", help="also print every run's metrics")
    st.add_argument(
        "--plotly-js",
        metavar="URL",
        help="report.html loads plotly.js from URL (e.g. ../plotly.min.js) instead of embedding it",
    )
    st.add_argument(
        "--rescore",
        action="store_true",
        help="run nothing: rewrite the outputs from the runs stored in --out (their metrics as stored)",
    )
    st.set_defaults(func=cmd_study)

    ab = sub.add_parser("ablate", help="walk from as_coded to paper one decision point at a time")
    ab.add_argument("case", choices=("cstr", "subsea"))
    ab.add_argument("--algorithms", default="baseline,ecm,jsdr", help="comma-separated")
    ab.add_argument("--seeds", default="20", help="N (seeds 1..N), A-B, or a comma list")
    ab.add_argument("--workers", type=int, default=max(1, os.cpu_count() or 1), help="local processes")
    ab.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786): run on the cluster")
    ab.add_argument("--out", default="out/ablation", help="results folder (resumes what is stored there)")
    ab.add_argument("--no-recorded", action="store_true", help="seeds only (no run on the recorded streams)")
    settable(ab)
    ab.set_defaults(func=cmd_ablate)

    ev = sub.add_parser("evidence", help="run (or resume) every study behind docs/results.md")
    ev.add_argument("--out", default="out/evidence", help="folder of the stored outputs")
    ev.add_argument("--seeds", type=int, default=20, help="seeds of the ablations and CSTR studies")
    ev.add_argument("--headline-seeds", type=int, default=50, help="seeds of the subsea headline study")
    ev.add_argument("--sensitivity-seeds", type=int, default=10, help="seeds of each sensitivity sweep")
    ev.add_argument("--workers", type=int, default=2, help="local processes")
    ev.add_argument("--dask", type=int, metavar="N", help="run on a Dask LocalCluster of N processes instead")
    ev.add_argument("--cycles", type=int, help="shorten every run to this horizon (a quick check of the pipeline)")
    ev.add_argument("--only", help="comma-separated job names")
    ev.set_defaults(func=cmd_evidence)

    rs = sub.add_parser("results", help="write docs/results.md from the stored outputs of idopt evidence")
    rs.add_argument("evidence", nargs="?", default="out/evidence", help="folder written by idopt evidence")
    rs.add_argument("--docs", default="docs", help="where results.md and results/ go")
    rs.add_argument("--no-png", action="store_true", help="interactive HTML only (no Chromium needed)")
    rs.set_defaults(func=cmd_results)

    cl = sub.add_parser("claims", help="check every claim of the paper on both methods; write the claims document")
    cl.add_argument("--seeds", default="10", help="N (seeds 1..N), A-B, or a comma list")
    cl.add_argument("--out", default="out/claims", help="runs folder (resumes what is stored there)")
    cl.add_argument("--doc", default="docs/claims.md", help="the document to write")
    cl.add_argument("--workers", type=int, default=1, help="local processes")
    cl.set_defaults(func=cmd_claims)

    s = sub.add_parser("serve", help="start the operator service")
    s.add_argument("--host", default=None)
    s.add_argument("--port", type=int, default=None)
    s.add_argument(
        "--plant-server",
        metavar="SCENARIO",
        help="also serve this scenario's simulated plant over OPC UA (IDOPT_PLANT_SERVER_* settings)",
    )
    s.set_defaults(func=cmd_serve)

    t = sub.add_parser("token", help="named bearer tokens of the service (create, revoke, list)")
    tsub = t.add_subparsers(dest="token_command", required=True)
    tc = tsub.add_parser("create", help="make a token for a person or program; printed once")
    tc.add_argument("name", help="who it is for (the audit's actor)")
    tc.add_argument("--role", choices=("viewer", "operator", "engineer"), required=True)
    tr = tsub.add_parser("revoke", help="refuse a token from now on")
    tr.add_argument("name")
    tsub.add_parser("list", help="every token's name, role and dates (never the token)")
    t.set_defaults(func=cmd_token)

    ps = sub.add_parser("plant-server", help="serve a scenario's simulated plant over OPC UA")
    ps.add_argument("scenario", help="scenario file, or the name of one in scenarios/")
    settable(ps)
    ps.add_argument("--seed", type=int, help="noise seed (default: the scenario's)")
    ps.add_argument("--noise", help="recorded standard normals (reference/noise format)")
    ps.add_argument("--endpoint", default="opc.tcp://127.0.0.1:4840/idopt/", help="where to listen")
    ps.add_argument(
        "--settle", type=float, default=1.0, help="seconds from a setpoint write to the next steady state (default 1)"
    )
    ps.add_argument(
        "--period",
        type=float,
        default=10.0,
        help="seconds between steady states without a write (default 10; 0: only after writes)",
    )
    ps.add_argument(
        "--security",
        metavar="DIR",
        help="Basic256Sha256 SignAndEncrypt only: the server's "
        "certificate DIR/server.der and key DIR/server.pem (made if absent), the trusted client "
        "certificates in DIR/trusted/",
    )
    ps.add_argument("--user", help="admit this user name only (its password: IDOPT_PLANT_SERVER_PASSWORD)")
    ps.add_argument("--node-map", metavar="FILE", help="write the node map of a run against this server (JSON)")
    ps.set_defaults(func=cmd_plant_server)

    cert = sub.add_parser("certificate", help="make a self-signed OPC UA application certificate and key")
    cert.add_argument("folder")
    cert.add_argument("name", help="file names: NAME.der (certificate), NAME.pem (key)")
    cert.add_argument("--uri", default="urn:idopt:client", help="application URI (default urn:idopt:client)")
    cert.add_argument("--server", action="store_true", help="a server's certificate (else a client's)")
    cert.add_argument("--days", type=int, default=365)
    cert.set_defaults(func=cmd_certificate)
    return p


def _command_line(args) -> str:
    """The command as the outputs record it: ``idopt`` and the arguments it was given (by the
    shell or by a caller of :func:`main`), quoted for a shell."""
    import shlex

    return "idopt " + shlex.join(args.argv)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command, as the outputs record it
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        return args.func(args)
    except INPUT_ERRORS as exc:
        err.print(Text("error: ", style="red") + Text(str(exc)), soft_wrap=True)
        return 2
    except PlantFailure as exc:
        err.print(Text("plant failure: ", style="red") + Text(str(exc)), soft_wrap=True)
        return 1
    except SolverFailure as exc:  # on_solver_failure: stop
        err.print(Text("solver failure: ", style="red") + Text(str(exc)), soft_wrap=True)
        return 1
    except KeyboardInterrupt:
        err.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
