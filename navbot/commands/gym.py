"""``navbot gym ENV_ID``: train NavBrain on any Gymnasium environment, write its curve.

The greedy policy is evaluated every ``--eval-every`` env steps (mean return over
``--eval-episodes`` seeded episodes). Writes ``curve.csv``, ``curve.png`` and
``summary.json`` per seed (and a combined plot and summary with ``--seeds K``), and prints
the env steps at which the env's ``spec.reward_threshold`` was first reached.
Needs the optional extra: ``pip install navbot[gym]``.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

from navbot.commands.common import parse_overrides, positive_int, write_rows_csv

_BRAIN_KEYS = ("learner", "out_of_box")


def register(sub) -> None:
    p = sub.add_parser(
        "gym",
        help="train NavBrain on a Gymnasium environment (needs navbot[gym])",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    p.add_argument("env_id", help='a registered Gymnasium id, e.g. "MountainCar-v0"')
    p.add_argument("--steps", type=positive_int, default=100_000, help="env steps per seed")
    p.add_argument("--seed", type=int, default=0, help="first run seed")
    p.add_argument("--seeds", type=positive_int, default=1, help="number of seeds (seed, seed+1..)")
    p.add_argument("--eval-every", type=positive_int, default=5000, help="env steps between evals")
    p.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=20,
        help="seeded episodes per greedy evaluation (the README's figures use 100)",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="mean return that counts as solved (default: the env spec's reward_threshold; "
        "some envs, e.g. Pendulum-v1, have none)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="config override, repeatable: 'learner' and 'out_of_box' go to the brain, other "
        "keys to the learner's config (e.g. --set tau_s=0.1)",
    )
    p.add_argument(
        "--obs-bounds",
        default=None,
        metavar="auto|JSON",
        help="observation bounds for unbounded dimensions: 'auto' (random-policy probe) or "
        "JSON [[low...], [high...]] with null to keep the env's bound",
    )
    p.add_argument(
        "--stop-when-solved",
        action="store_true",
        help="stop a seed at the first evaluation that reaches the reward threshold",
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/gym-...)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def _brain_config(env_id: str, overrides: dict) -> dict:
    from navbot.gym_brain import default_config

    cfg = default_config(env_id)
    for key, value in overrides.items():
        if key in _BRAIN_KEYS:
            if key == "learner" and value != cfg["learner"]:
                cfg["learner_config"] = {}  # the preset belongs to the default learner
            cfg[key] = value
        else:
            cfg["learner_config"][key] = value
    return cfg


def _parse_bounds(text: str | None):
    if text is None or text == "auto":
        return text
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        raise ValueError(
            f"--obs-bounds must be 'auto' or JSON [[low...], [high...]], got {text!r}"
        ) from None
    return value


def write_curve_csv(path: Path, curve: list[dict]) -> None:
    from navbot.gym_brain import CURVE_FIELDS as FIELDS

    write_rows_csv(path, curve, FIELDS)


def solve_summary(solved: list[int | None], budget: int) -> dict:
    """Median and spread of steps-to-solve; an unsolved seed counts as ``> budget``."""
    import numpy as np

    n = len(solved)
    ok = sorted(s for s in solved if s is not None)
    vals = np.array([s if s is not None else np.inf for s in solved], dtype=float)
    med = float(np.median(vals)) if n else float("nan")
    return {
        "seeds": n,
        "solved": len(ok),
        "median": None if not np.isfinite(med) else med,
        "min": ok[0] if ok else None,
        "max": ok[-1] if len(ok) == n and ok else None,
        "q25": _finite(np.quantile(vals, 0.25, method="nearest")) if n else None,
        "q75": _finite(np.quantile(vals, 0.75, method="nearest")) if n else None,
        "budget": budget,
    }


def _finite(v) -> float | None:
    return float(v) if v is not None and abs(float(v)) != float("inf") else None


def _fmt(v, budget: int | None = None) -> str:
    if v is None:
        return "n/a" if budget is None else f"> {budget:,} (not reached)"
    return f"{v:,.0f}"


def _print_solve_lines(args, total: dict, runs: list, thr: float) -> None:
    import numpy as np

    s = total["steps_to_solve"]
    print(
        f"steps to reach {thr}: solved {s['solved']}/{s['seeds']} seeds within "
        f"{args.steps:,}; median {_fmt(s['median'], args.steps)} (quartiles {_fmt(s['q25'])}.."
        f"{_fmt(s['q75'])}, range {_fmt(s['min'])}..{_fmt(s['max'])}); eval every "
        f"{args.eval_every:,} steps; {total['wall_seconds']:.0f} s wall, "
        f"{total['cpu_seconds']:.0f} s CPU"
    )
    if args.stop_when_solved:
        return
    # "stays solved" only counts a seed whose run stayed solved over two or more evaluations
    last = {r.seed: r.curve[-1]["env_steps"] for r in runs}
    stay = [
        r.stable_from for r in runs if r.stable_from is not None and r.stable_from < last[r.seed]
    ]
    only_last = sum(1 for r in runs if r.stable_from is not None and r.stable_from == last[r.seed])
    line = f"stayed >= {thr} through the end of the run: {len(stay)}/{len(runs)} seeds"
    if stay:
        line += (
            f", from a median of {np.median(stay):,.0f} env steps "
            f"(range {min(stay):,}..{max(stay):,})"
        )
    if only_last:
        line += f"; {only_last} more seed(s) solved at their last evaluation only"
    print(line)
    tails = np.array(total["tail_mean_return"])
    fracs = [f for f in total["tail_solved_fraction"] if f is not None]
    print(
        f"second half of the run: greedy mean return {np.median(tails):.2f} median over "
        f"seeds (range {tails.min():.2f}..{tails.max():.2f})"
        + (f", {100 * np.mean(fracs):.0f}% of its evaluations >= {thr}" if fracs else "")
    )


def plot_weights(path: Path, geometry: list[dict], title: str) -> Path | None:
    """The case base's distance weights (and Delta_s) over env steps; None if constant."""
    import numpy as np

    W = np.array([g["state_weights"] for g in geometry], dtype=float)
    D = np.array([g["delta_s"] for g in geometry], dtype=float)
    if np.all(W == W[0]) and np.all(D == D[0]):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = [g["env_steps"] for g in geometry]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for t in range(W.shape[1]):
        ax.plot(xs, W[:, t], marker="o", ms=3, label=f"input {t}")
    ax.set_yscale("log")
    ax.set_xlabel("env steps")
    ax.set_title("learned distance weights w_t")
    ax.legend(fontsize=8)
    bx.plot(xs, D, marker="o", ms=3)
    bx.set_xlabel("env steps")
    bx.set_title("density threshold Delta_s")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def run(args) -> int:
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        print(
            "navbot gym: error: Gymnasium is not installed; `pip install navbot[gym]`",
            file=sys.stderr,
        )
        return 2
    from navbot.gym_brain import train_gym
    from navbot.io import atomic_write_json
    from navbot.plots import plot_curves
    from navbot.progress import Progress

    cfg = _brain_config(args.env_id, parse_overrides(args.set))
    bounds = _parse_bounds(args.obs_bounds)
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", args.env_id)
    name = f"gym-{slug}-s{args.seed}" + (f"-x{args.seeds}" if args.seeds > 1 else "")
    out = args.out or Path("runs") / name
    runs = []
    t_all = time.perf_counter()
    for seed in range(args.seed, args.seed + args.seeds):
        progress = Progress(args.steps, label=f"{args.env_id} seed {seed}", enabled=not args.quiet)
        t0 = time.perf_counter()
        res = train_gym(
            args.env_id,
            args.steps,
            seed=seed,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            config=cfg,
            obs_bounds=bounds,
            stop_when_solved=args.stop_when_solved,
            progress=progress,
            threshold=args.threshold,
        )
        wall = time.perf_counter() - t0
        progress.close(ret=f"{res.curve[-1]['mean_return']:.1f}")
        folder = out if args.seeds == 1 else out / f"seed{seed}"
        write_curve_csv(folder / "curve.csv", res.curve)
        summary = {**res.summary(), "wall_seconds": round(wall, 3), "config": cfg}
        if res.geometry:
            summary["geometry"] = res.geometry
            plot_weights(folder / "weights.png", res.geometry, f"{args.env_id} seed {seed}")
        atomic_write_json(folder / "summary.json", summary)
        runs.append(res)
        thr = res.reward_threshold
        when = (
            f"reached at {res.solved_at:,} env steps"
            if res.solved_at is not None
            else "not reached"
        )
        goal = (
            f"reward threshold {thr}: {when}"
            if thr is not None
            else "no reward threshold (none in the env spec; pass --threshold)"
        )
        print(
            f"seed {seed}: {res.curve[-1]['env_steps']:,} env steps "
            f"({res.curve[-1]['episodes']} episodes), greedy mean return "
            f"{res.curve[-1]['mean_return']:.2f} (best {summary['best_mean_return']:.2f}); "
            f"{goal}; {wall:.1f} s wall, {res.cpu_seconds:.1f} s CPU"
        )
    label = f"{cfg['learner']} NavBrain"
    thr = runs[0].reward_threshold
    if args.stop_when_solved and args.seeds > 1:
        # seeds stop at different steps: one line each (a median would end at the shortest)
        curves = {f"seed {r.seed}": [r.curve] for r in runs}
    else:
        curves = {label: [r.curve for r in runs]}
    png = plot_curves(
        out / "curve.png",
        curves,
        title=f"NavBrain on {args.env_id}, {args.seeds} seed(s) from {args.seed}",
        x="env_steps",
        y="mean_return",
        references=None if thr is None else {"reward threshold": thr},
    )
    if args.seeds > 1:
        total = {
            "env_id": args.env_id,
            "seeds": list(range(args.seed, args.seed + args.seeds)),
            "solved_at": [r.solved_at for r in runs],
            "steps_to_solve": solve_summary([r.solved_at for r in runs], args.steps),
            "stable_from": [r.stable_from for r in runs],
            "tail_mean_return": [round(r.tail()[0], 3) for r in runs],
            "tail_solved_fraction": [r.tail()[1] for r in runs],
            "steps_to_stay_solved": solve_summary([r.stable_from for r in runs], args.steps),
            "train_seconds": round(sum(r.train_seconds for r in runs), 3),
            "eval_seconds": round(sum(r.eval_seconds for r in runs), 3),
            "wall_seconds": round(time.perf_counter() - t_all, 3),
            "cpu_seconds": round(sum(r.cpu_seconds for r in runs), 3),
            "config": cfg,
            "eval_every": args.eval_every,
            "eval_episodes": args.eval_episodes,
        }
        atomic_write_json(out / "summary.json", total)
        if thr is not None:
            _print_solve_lines(args, total, runs, thr)
        print(f"wrote {out / 'summary.json'}")
    print(f"wrote {out}{'/seed*' if args.seeds > 1 else ''}/curve.csv")
    print(f"wrote {png}")
    return 0
