"""``navbot run SCENARIO``: run a scenario file (all learners x seeds) into a run folder."""

from __future__ import annotations

import sys
from pathlib import Path

from navbot.commands.common import nonnegative_int, positive_int


def register(sub) -> None:
    from navbot.experiments.backends import BACKENDS

    p = sub.add_parser("run", help="run an experiment scenario (scenarios/*.toml)")
    p.add_argument("scenario", type=Path, help="a scenario file, e.g. scenarios/fig2.toml")
    p.add_argument("--seeds", type=positive_int, default=None, help="run seeds 0..N-1 instead")
    p.add_argument("--quick", action="store_true", help="the scenario's [quick] budgets")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/NAME-TIME)")
    p.add_argument(
        "--workers",
        type=nonnegative_int,
        default=2,
        help="parallel worker processes (0: in-process)",
    )
    p.add_argument("--backend", choices=sorted(BACKENDS), default="local")
    p.add_argument(
        "--address", default=None, help="Ray cluster to join (with --backend ray; else a local Ray)"
    )
    p.add_argument("--retries", type=nonnegative_int, default=1, help="re-runs of a failed task")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.add_argument(
        "--resume",
        action="store_true",
        help="with --out: keep the runs already finished there, run only the others",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="with --out: run nothing; metrics, plots and claims from the runs on disk",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from navbot.experiments.claims import render_claims, write_claims
    from navbot.experiments.runner import run_scenario
    from navbot.experiments.scenario import load_scenario

    if (args.resume or args.report_only) and args.out is None:
        raise ValueError("--resume / --report-only need --out DIR (an existing run folder)")
    scenario = load_scenario(args.scenario, quick=args.quick, seeds=args.seeds)
    if not args.report_only:
        from navbot.warmup import warmup

        warmup(verbose=True)  # once here, so the workers load the kernels instead of compiling
    if args.address is not None:
        import os

        if args.backend != "ray":
            raise ValueError(f"--address {args.address!r} needs --backend ray")

        os.environ["RAY_ADDRESS"] = args.address  # read by RayBackend (and by ray.init)
    run_dir, summary = run_scenario(
        scenario,
        out=args.out,
        backend=args.backend,
        workers=args.workers,
        retries=args.retries,
        show_progress=not args.no_progress,
        resume=args.resume,
        report_only=args.report_only,
    )
    print(
        f"{scenario.name}{' (quick)' if scenario.quick else ''}: {len(summary['runs'])} runs "
        f"in {summary['wall_seconds']:.1f} s"
    )
    for label, m in summary.get("metrics", {}).items():
        if "final_mean_steps" not in m:  # other experiment kinds (arena) have other metrics
            medians = [
                f"{k} {v['median']:.3g}"
                for k, v in m.items()
                if isinstance(v, dict) and isinstance(v.get("median"), int | float)
            ]
            print(f"  {label:<24} " + ", ".join(medians[:6]))
            continue
        f = m["final_mean_steps"]
        line = (
            f"  {label:<24} final greedy mean {f['median']:.1f} steps "
            f"(min {f['min']:.1f}, max {f['max']:.1f}, {f['n']} seeds)"
        )
        if "recovery_episodes" in m:
            r = m["recovery_episodes"]["median"]
            line += f"; worst recovery {'never' if r is None else f'{r:.0f} episodes'}"
        if "drift_ratio" in m:
            line += f"; drift/stationary {m['drift_ratio']['median']:.3f}"
        print(line)
    refs = summary.get("references", {})
    if "optimum" in refs:
        grid = refs["optimum"].get("grid")
        note = f" on a {grid}x{grid} grid" if grid else ""
        if scenario.quick and grid:
            note += " (quick mode: a coarser grid than the full run's, so a little higher)"
        print(
            f"  optimum {refs['optimum']['mean_at_a0']:.2f}{note}, velocity heuristic "
            f"{refs['heuristic']['mean_at_a0']:.2f} (at A0)"
        )
    if summary.get("missing_runs"):
        print(
            f"  partial: {len(summary['missing_runs'])} run(s) not on disk: "
            f"{', '.join(summary['missing_runs'])}"
        )
    failed = [e for e in summary["expect"] if e["ok"] is False]
    for e in summary["expect"]:
        print(
            f"  expect {e['check']}: {e['value']} vs {e['bound']} -> "
            f"{'ok' if e['ok'] else 'FAILED'}"
        )
    written = ["summary.json", "curves/*.csv", *summary.get("plots", [])]
    if summary.get("claims"):
        print()
        print(render_claims([run_dir]), end="")
        written.insert(1, write_claims(run_dir).name)
    print(f"\nwrote {run_dir}/ ({', '.join(written)})")
    bad = [r for r in summary["runs"] if not r["ok"]]
    if bad:
        print(f"{len(bad)} run(s) failed: {', '.join(r['task'] for r in bad)}", file=sys.stderr)
        return 1
    return 3 if failed else 0
