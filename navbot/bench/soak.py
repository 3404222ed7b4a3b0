"""Long play: one NavBrain bot on Mountain-Car for N ticks; speed, memory, Q range, score.

The game loop of the README (``act``, world step, ``reward`` with ``final_obs`` at the
time limit, respawn) runs ``--ticks`` ticks. At ``--points`` evenly spaced checkpoints it
records: ticks/s over the last stretch (wall clock; the world step included), the
process's resident memory (RSS, from /proc), the range of the raw case values ``q_ij``
and of the interpolated greedy value ``max_a Q(s, a)`` over the evaluation starts, the
case count and evictions, and the greedy score (mean steps to the goal from the
``--grid`` x ``--grid`` evaluation starts, capped at 500; the paper's protocol at 50).
RSS growth per million ticks is the slope from the first checkpoint at or after
``--warmup`` ticks to the last (allocation by numba compilation and the case base's
growth come first). Writes ``soak.csv``, ``soak.json`` and ``soak.png`` to ``--out``.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from pathlib import Path

import numpy as np

__all__ = ["add_arguments", "run", "soak"]

FIELDS = (
    "ticks", "ticks_per_s", "rss_mb", "q_case_min", "q_case_max", "v_min", "v_max",
    "cases", "evicted", "greedy_mean_steps", "success",
)  # fmt: skip


def add_arguments(p) -> None:
    p.add_argument("--ticks", type=int, default=1_000_000, help="ticks to play")
    p.add_argument("--points", type=int, default=20, help="checkpoints over the run")
    p.add_argument("--warmup", type=int, default=1_000_000, help="RSS slope starts here")
    p.add_argument("--grid", type=int, default=50, help="evaluation starts per dimension")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--learner-config", default="{}", help="case-based config as JSON")
    p.add_argument("--max-cases", type=int, default=None, help="case cap (sets max_cases)")
    p.add_argument("--no-value-bound", action="store_true", help="value_bound = false")
    p.add_argument("--out", default="runs/soak", help="directory for soak.csv/json/png")
    p.add_argument(
        "--compare",
        nargs="+",
        metavar="LABEL=GLOB",
        help="plot earlier runs side by side instead of playing: each LABEL=GLOB names the "
        "run directories (with soak.json) of one curve; writes compare.png/.csv to --out",
    )


def _rss_mb() -> float:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):  # not Linux
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def soak(ticks: int, points: int, seed: int, learner_config: dict, grid: int = 50, progress=None):
    """Play and return the checkpoint rows (dicts with ``FIELDS``) and the brain."""
    from navbot import NavBrain
    from navbot.evaluation import evaluate_policy, grid_starts
    from navbot.worlds import MountainCar

    game = MountainCar(max_episode_steps=200)
    config = {"learner": "case-based", "learner_config": learner_config}
    # compile the kernels first: the figures are about long play, not the first seconds
    brain = NavBrain(game.observation_space, game.action_space, config, seed=seed, warmup="now")
    starts = grid_starts(game.observation_space, grid)
    marks = sorted({max(1, round(ticks * (i + 1) / points)) for i in range(points)})
    rows, done, obs = [], 0, game.reset(seed=seed)[0]
    act, reward, step, reset = brain.act, brain.reward, game.step, game.reset
    for mark in marks:
        t0 = time.perf_counter()
        for _ in range(mark - done):
            obs2, r, at_goal, time_up, _ = step(act(obs))
            reward(r, terminal=at_goal, truncated=time_up, final_obs=obs2 if time_up else None)
            obs = reset()[0] if at_goal or time_up else obs2
        wall = time.perf_counter() - t0
        tick_rate = (mark - done) / wall if wall > 0 else float("nan")
        done = mark
        cb = brain.learner.cases
        q = cb.Q[: cb.n]
        v = brain.learner.q_values(starts).max(axis=1)
        ev = evaluate_policy(game, lambda s: brain.act_batch(s, explore=False), starts)
        st = brain.stats()["learner_stats"]
        rows.append(
            {
                "ticks": done,
                "ticks_per_s": tick_rate,
                "rss_mb": _rss_mb(),
                "q_case_min": float(q.min()),
                "q_case_max": float(q.max()),
                "v_min": float(v.min()),
                "v_max": float(v.max()),
                "cases": int(st["items"]),
                "evicted": int(st["evicted"]),
                "greedy_mean_steps": ev.mean,
                "success": ev.success,
            }
        )
        if progress is not None:
            progress.update(done, score=round(ev.mean, 1), cases=st["items"])
    return rows, brain


def rss_slope(rows: list[dict], warmup: int) -> float:
    """RSS growth in MB per million ticks, from the first row at or after ``warmup``."""
    ref = next((r for r in rows if r["ticks"] >= warmup), rows[0])
    last = rows[-1]
    if last["ticks"] == ref["ticks"]:
        return float("nan")
    return (last["rss_mb"] - ref["rss_mb"]) / (last["ticks"] - ref["ticks"]) * 1e6


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["ticks"] for r in rows], dtype=float)
    col = {k: np.array([r[k] for r in rows], dtype=float) for k in FIELDS}
    fig, ax = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    ax[0, 0].plot(t, col["greedy_mean_steps"], "o-")
    ax[0, 0].set_ylabel("greedy mean steps to goal")
    ax[0, 1].fill_between(t, col["q_case_min"], col["q_case_max"], alpha=0.3, label="case q_ij")
    ax[0, 1].fill_between(t, col["v_min"], col["v_max"], alpha=0.5, label="max_a Q(s, a)")
    ax[0, 1].set_ylabel("value range")
    ax[0, 1].legend()
    ax[1, 0].plot(t, col["rss_mb"], "o-")
    ax[1, 0].set_ylabel("RSS (MB)")
    ax[1, 1].plot(t, col["ticks_per_s"], "o-")
    ax[1, 1].set_ylabel("ticks/s (loaded machine)")
    for a in ax[1]:
        a.set_xlabel("ticks")
    for a in ax.flat:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def compare(specs: list[str], out: Path) -> int:
    """Median and min-max over seeds of the greedy score and the value ranges, per label."""
    import glob

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = {}
    for spec in specs:
        label, sep, pattern = spec.rpartition("=")
        dirs = sorted(d for d in glob.glob(pattern) if (Path(d) / "soak.json").is_file())
        if not sep or not dirs:
            raise SystemExit(f"--compare {spec!r}: expected LABEL=GLOB matching run directories")
        curves[label] = [json.loads((Path(d) / "soak.json").read_text())["rows"] for d in dirs]
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    lines = ["label,ticks,runs,greedy_median,greedy_min,greedy_max,q_case_min,q_case_max,"
             "v_min,v_max"]  # fmt: skip
    print(
        "| curve | ticks | runs | greedy steps median (min..max) | case q range | max_a Q range |"
    )
    print("|---|---|---|---|---|---|")
    for label, runs in curves.items():
        n = min(len(r) for r in runs)
        t = np.array([r["ticks"] for r in runs[0][:n]], dtype=float)
        g = np.array([[r["greedy_mean_steps"] for r in run[:n]] for run in runs])
        qlo = np.min([[r["q_case_min"] for r in run[:n]] for run in runs], axis=0)
        qhi = np.max([[r["q_case_max"] for r in run[:n]] for run in runs], axis=0)
        vlo = np.min([[r["v_min"] for r in run[:n]] for run in runs], axis=0)
        vhi = np.max([[r["v_max"] for r in run[:n]] for run in runs], axis=0)
        med = np.median(g, axis=0)
        (ln,) = ax[0].plot(t, med, "o-", label=f"{label} (median of {len(runs)})")
        ax[0].fill_between(t, g.min(axis=0), g.max(axis=0), alpha=0.2, color=ln.get_color())
        ax[1].fill_between(t, qlo, qhi, alpha=0.25, color=ln.get_color(), label=f"{label}: q_ij")
        ax[1].plot(t, vlo, "--", color=ln.get_color(), label=f"{label}: max_a Q range")
        ax[1].plot(t, vhi, "--", color=ln.get_color())
        for i in range(n):
            lines.append(f"{label},{int(t[i])},{len(runs)},{med[i]},{g[:, i].min()},"
                         f"{g[:, i].max()},{qlo[i]},{qhi[i]},{vlo[i]},{vhi[i]}")  # fmt: skip
            print(
                f"| {label} | {int(t[i])} | {len(runs)} | {med[i]:.1f} ({g[:, i].min():.1f}.."
                f"{g[:, i].max():.1f}) | {qlo[i]:.1f} .. {qhi[i]:.1f} | {vlo[i]:.1f} .. "
                f"{vhi[i]:.1f} |"
            )
    ax[0].set_ylabel("greedy mean steps to the goal (2500 starts)")
    ax[1].set_ylabel("value range over all runs")
    for a in ax:
        a.set_xlabel("ticks")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("NavBrain soak on Mountain-Car: " + " vs ".join(curves))
    fig.tight_layout()
    fig.savefig(out / "compare.png", dpi=100)
    plt.close(fig)
    (out / "compare.csv").write_text("\n".join(lines) + "\n")
    print(f"wrote {out}/compare.png, compare.csv")
    return 0


def run(args) -> int:
    from navbot.progress import Progress

    if args.compare:
        return compare(args.compare, Path(args.out))

    try:
        cfg = json.loads(args.learner_config)
    except ValueError as exc:
        raise SystemExit(f"--learner-config is not JSON: {exc}") from exc
    if not isinstance(cfg, dict):
        raise SystemExit("--learner-config must be a JSON object")
    if args.max_cases is not None:
        cfg["max_cases"] = args.max_cases
    if args.no_value_bound:
        cfg["value_bound"] = False
    if args.ticks < 1 or args.points < 1:
        raise SystemExit("--ticks and --points must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    prog = Progress(args.ticks, "soak")
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rows, brain = soak(args.ticks, args.points, args.seed, cfg, args.grid, prog)
    prog.close()
    for w in caught:
        print(f"warning: {w.message}")
    slope = rss_slope(rows, args.warmup)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"navbot bench soak: {args.ticks} ticks, seed {args.seed}, config {cfg}")
    print(f"load average {load:.1f} (2 cores shared: ticks/s are inflated by the load)")
    head = ("ticks", "ticks/s", "RSS MB", "case q min..max", "max_a Q min..max", "cases",
            "evicted", "greedy steps")  # fmt: skip
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print(
            f"| {r['ticks']} | {r['ticks_per_s']:.0f} | {r['rss_mb']:.1f} | "
            f"{r['q_case_min']:.1f} .. {r['q_case_max']:.1f} | {r['v_min']:.1f} .. "
            f"{r['v_max']:.1f} | {r['cases']} | {r['evicted']} | {r['greedy_mean_steps']:.1f} |"
        )
    ref = next((r for r in rows if r["ticks"] >= 1_000_000), None)
    print(f"RSS growth: {slope:.3f} MB per million ticks (from {args.warmup} ticks on)")
    if ref is not None:
        print(
            f"greedy mean steps: {ref['greedy_mean_steps']:.1f} at {ref['ticks']} ticks, "
            f"{rows[-1]['greedy_mean_steps']:.1f} at {rows[-1]['ticks']} ticks"
        )
    summary = {
        "ticks": args.ticks,
        "seed": args.seed,
        "learner_config": cfg,
        "rss_mb_per_million_ticks": slope,
        "load_average": load,
        "seconds": time.perf_counter() - t0,
        "warnings": [str(w.message) for w in caught],
        "rows": rows,
    }
    (out / "soak.json").write_text(json.dumps(summary, indent=2) + "\n")
    with open(out / "soak.csv", "w") as f:
        f.write(",".join(FIELDS) + "\n")
        for r in rows:
            f.write(",".join(repr(r[k]) for k in FIELDS) + "\n")
    plot(rows, out / "soak.png", f"NavBrain soak, Mountain-Car, seed {args.seed}, {cfg}")
    print(f"wrote {out}/soak.csv, soak.json, soak.png")
    return 0
