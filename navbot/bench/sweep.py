"""Ray's overhead: one small scenario on the local and Ray backends, side by side.

Runs the same scenario (a built-in tiny one, or ``--scenario``) on the local process pool,
then on a Ray started here with the same number of CPUs: first timing ``ray.init`` apart,
then the same scenario again on the warm Ray. Every run's curves are checked to be the same
bytes. Times are the harness's task phase (``summary["wall_seconds"]``: backend set-up,
all tasks, results written), without the metrics and plots that follow, which are the same
on every backend.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

BENCH_SCENARIO = """
name = "bench-sweep"
description = "navbot bench sweep: a small scenario to time the backends"
seeds = 4
steps = 6000
eval_every = 2000
eval_grid = 10
eval_cap = 200
optimum = { enabled = false }

[learners.tabular]
config = { bins = 20 }

[learners.coarse]
learner = "tabular"
config = { bins = 10 }
"""


def add_arguments(p) -> None:
    p.add_argument("--scenario", type=Path, default=None, help="a scenario file (default: tiny)")
    p.add_argument("--quick", action="store_true", help="the scenario's [quick] budgets")
    p.add_argument("--seeds", type=int, default=None, help="run seeds 0..N-1 instead")
    p.add_argument("--workers", type=int, default=2, help="CPUs of each backend (default 2)")
    p.add_argument("--repeat", type=int, default=1, help="warm local/Ray pairs to time")


def _curves(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run_dir / "curves").glob("*.csv"))}


def run(args) -> int:
    from navbot.experiments.runner import run_scenario
    from navbot.experiments.scenario import load_scenario

    if args.workers < 1 or args.repeat < 1:
        raise ValueError(f"--workers and --repeat must be >= 1, got {args.workers}, {args.repeat}")
    try:
        import ray
    except ImportError:
        print("navbot bench sweep: Ray is not installed (pip install 'navbot[ray]')")
        return 2
    if ray.is_initialized():
        raise ValueError("Ray is already initialized in this process: start-up cannot be timed")

    with tempfile.TemporaryDirectory(prefix="navbot-bench-sweep-") as tmp:
        tmp = Path(tmp)
        path = args.scenario
        if path is None:
            path = tmp / "bench-sweep.toml"
            path.write_text(BENCH_SCENARIO)
        sc = load_scenario(path, quick=args.quick, seeds=args.seeds)
        n = 0

        def once(backend: str) -> tuple[float, dict[str, bytes]]:
            nonlocal n
            n += 1
            out = tmp / f"run{n}-{backend}"
            _, summary = run_scenario(
                sc, out=out, backend=backend, workers=args.workers, show_progress=False
            )
            bad = [r["task"] for r in summary["runs"] if not r["ok"]]
            if bad:
                raise RuntimeError(f"{backend} backend: task(s) failed: {bad}")
            return summary["wall_seconds"], _curves(out)

        n_tasks = len(sc.spec["learners"]) * len(sc.spec["seeds"])
        print(
            f"scenario {sc.name}{' (quick)' if sc.quick else ''}: {n_tasks} runs, "
            f"{args.workers} CPUs per backend, Ray {ray.__version__}"
        )
        t_local, ref = once("local")
        t0 = time.perf_counter()
        ray.init(
            address="local",  # a new Ray, even if `ray start` left one running here
            num_cpus=args.workers,
            include_dashboard=False,
            log_to_driver=False,
            logging_level="WARNING",
            object_store_memory=128 * 1024**2,
        )
        t_init = time.perf_counter() - t0
        try:
            t_cold, curves = once("ray")
            same = curves == ref
            warm_local, warm_ray = [], []
            for _ in range(args.repeat):
                t, c = once("local")
                warm_local.append(t)
                same &= c == ref
                t, c = once("ray")
                warm_ray.append(t)
                same &= c == ref
        finally:
            t0 = time.perf_counter()
            ray.shutdown()
            t_down = time.perf_counter() - t0

    best_local = min([t_local, *warm_local])
    best_ray = min(warm_ray)
    rows = [
        ("local process pool, first run", t_local),
        (f"local process pool, best of {args.repeat} more", min(warm_local)),
        ("ray.init (start-up)", t_init),
        ("Ray, first run on the fresh Ray", t_cold),
        (f"Ray, warm, best of {args.repeat}", best_ray),
        ("ray.shutdown", t_down),
    ]
    for what, t in rows:
        print(f"  {what:<40} {t:7.2f} s")
    print(f"  curves identical on both backends: {'yes' if same else 'NO'}")
    print(
        f"ratio Ray / local: {(t_init + t_cold) / t_local:.2f}x with start-up "
        f"(ray.init + first run vs first local run), {t_cold / t_local:.2f}x first run "
        f"without ray.init, {best_ray / best_local:.2f}x warm (best vs best)"
    )
    return 0 if same else 1
