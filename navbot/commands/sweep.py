"""``navbot sweep SCENARIO --grid 'k=v1,v2;k2=...'``: rank learner configurations by a metric."""

from __future__ import annotations

import sys
from pathlib import Path

from navbot.commands.common import nonnegative_int, positive_int


def register(sub) -> None:
    from navbot.experiments.backends import BACKENDS
    from navbot.experiments.sweep import SWEEP_METRICS

    p = sub.add_parser(
        "sweep", help="run a grid of learner-config overrides x seeds; rank the configurations"
    )
    p.add_argument("scenario", type=Path, help="a scenario file, e.g. scenarios/fig2.toml")
    p.add_argument(
        "--grid",
        required=True,
        help="config overrides, e.g. 'tau_s=0.05,0.1;alpha=0.2,0.5' (cross product)",
    )
    p.add_argument("--learner", default=None, help="the learner label to sweep (if ambiguous)")
    p.add_argument("--seeds", type=positive_int, default=None, help="run seeds 0..N-1 instead")
    p.add_argument("--quick", action="store_true", help="the scenario's [quick] budgets")
    p.add_argument(
        "--metric",
        choices=sorted(SWEEP_METRICS),
        default=None,
        help="ranking metric (default: the scenario's [sweep] metric, else auc)",
    )
    p.add_argument("--out", type=Path, default=None, help="sweep folder (default runs/...)")
    p.add_argument("--backend", choices=sorted(BACKENDS), default="local")
    p.add_argument(
        "--address", default=None, help="Ray cluster to join (with --backend ray; else a local Ray)"
    )
    p.add_argument(
        "--workers", type=nonnegative_int, default=2, help="parallel workers (0: in-process)"
    )
    p.add_argument("--retries", type=nonnegative_int, default=1, help="re-runs of a failed task")
    p.add_argument("--top", type=positive_int, default=10, help="ranking rows to print")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.add_argument(
        "--resume",
        action="store_true",
        help="with --out: keep the runs already finished there, run only the others",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="with --out: run nothing; rank the runs on disk",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    import dataclasses
    import os

    from navbot.experiments.sweep import load_sweep, parse_grid, run_sweep

    if (args.resume or args.report_only) and args.out is None:
        raise ValueError("--resume / --report-only need --out DIR (an existing sweep folder)")
    grid = parse_grid(args.grid)  # syntax errors before anything is loaded
    scenario, settings = load_sweep(args.scenario, quick=args.quick, seeds=args.seeds)
    if args.metric is not None:
        settings = dataclasses.replace(settings, metric=args.metric)
    if args.address is not None:
        if args.backend != "ray":
            raise ValueError(f"--address {args.address!r} needs --backend ray")
        os.environ["RAY_ADDRESS"] = args.address  # read by RayBackend (and by ray.init)
    run_dir, summary = run_sweep(
        scenario,
        grid,
        learner=args.learner,
        settings=settings,
        out=args.out,
        backend=args.backend,
        workers=args.workers,
        retries=args.retries,
        show_progress=not args.no_progress,
        resume=args.resume,
        report_only=args.report_only,
    )
    keys = [k for k, _ in summary["grid"]]
    n_runs = len(summary["runs"])
    print(
        f"sweep {scenario.name}{' (quick)' if scenario.quick else ''}, learner "
        f"{summary['learner']['label']}: {len(summary['configs'])} configurations x "
        f"{len(summary['seeds'])} seeds = {n_runs} runs in {summary['wall_seconds']:.1f} s; "
        f"ranked by {summary['metric']} (median over seeds, lower is better)"
    )
    for e in summary["ranking"][: args.top]:
        vals = ", ".join(f"{k}={e['values'][k]}" for k in keys)
        med = "never" if e["median"] is None else f"{e['median']:.4g}"
        extra = f", {e['failed']} failed" if e["failed"] else ""
        extra += f", {e['never']} never reached" if e["never"] else ""
        print(f"  {e['rank']:>3}. {vals:<40} {med:>10}  ({e['seeds']} seeds{extra})")
    print(f"wrote {run_dir}/ ({', '.join(summary['files'])}, runs.jsonl, curves/*.csv)")
    if summary["failed"]:
        print(
            f"{len(summary['failed'])} run(s) failed: {', '.join(summary['failed'])}",
            file=sys.stderr,
        )
        return 1
    return 0
