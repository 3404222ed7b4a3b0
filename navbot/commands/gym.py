"""``navbot gym ENV_ID``: train NavBrain on any Gymnasium environment, write its curve.

The greedy policy is evaluated every ``--eval-every`` env steps (mean return over
``--eval-episodes`` seeded episodes). Writes ``curve.csv``, ``curve.png`` and
``summary.json`` per seed (and a combined plot and summary with ``--seeds K``), and prints
the env steps at which the env's ``spec.reward_threshold`` was first reached.
Needs the optional extra: ``pip install navbot[gym]``.

The seeds are tasks of the ``gym`` run kind (``navbot.experiments.gym_kind``) run by the
harness: ``--workers``/``--backend`` as for ``navbot run``; ``--resume`` keeps the seeds
already finished in ``--out`` (same task, files on disk) and ``--report-only`` runs nothing.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

from navbot.commands.common import nonnegative_int, parse_overrides, positive_int

_BRAIN_KEYS = ("learner", "out_of_box")


def register(sub) -> None:
    from navbot.experiments.backends import BACKENDS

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
    p.add_argument(
        "--workers",
        type=nonnegative_int,
        default=0,
        help="parallel worker processes (0: the seeds one after another, in-process)",
    )
    p.add_argument("--backend", choices=sorted(BACKENDS), default="local")
    p.add_argument(
        "--retries",
        type=nonnegative_int,
        default=0,
        help="re-runs of a seed that raised (a seed is deterministic: default none)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="with --out: keep the seeds already finished there, run only the others",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="with --out: run nothing; the combined plot and summary from the seeds on disk",
    )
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


def _preset_note(env_id: str, cfg: dict, overrides: dict) -> str:
    """A note when ``--set`` fields replace NavBrain's default preset without saying so.

    A case-based learner config with fields and no ``preset`` starts from the field
    defaults (NavBrain's rule for a non-empty config, ``with_default_preset``), so ``--set
    gamma=0.9`` alone also drops the default preset's other fields: easy to miss, and it
    changes every figure. No note where the env's own config already had no preset.
    """
    from navbot.gym_brain import default_config
    from navbot.learners.case_based_config import DEFAULT_PRESET, with_default_preset

    if cfg["learner"] != "case-based" or "preset" in overrides:
        return ""
    before = with_default_preset(default_config(env_id)["learner_config"])["preset"]
    if with_default_preset(cfg["learner_config"])["preset"] != "" or before == "":
        return ""
    fields = [k for k in overrides if k not in _BRAIN_KEYS]
    return (
        f"navbot gym: note: --set {', '.join(fields)} without preset: the learner starts "
        f"from the field defaults, not NavBrain's default preset {DEFAULT_PRESET!r}; add "
        f"--set preset={DEFAULT_PRESET} to keep it (--set preset= keeps the field defaults "
        "and silences this note)"
    )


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
    from navbot.experiments.gym_kind import curve_csv
    from navbot.io import atomic_write_bytes

    atomic_write_bytes(path, curve_csv(curve, lineterminator="\r\n"))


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


def _preflight(env_id: str, cfg: dict, bounds) -> None:
    """The env id, the observation bounds and the brain config, checked before any seed runs."""
    import copy

    import gymnasium as gym
    import numpy as np

    from navbot.brain import NavBrain
    from navbot.gym_brain import navbot_spaces

    try:
        import navbot.gym  # noqa: F401  (registers the navbot/... ids)
    except ImportError:  # pragma: no cover
        pass
    try:
        env = gym.make(env_id)
    except gym.error.Error as exc:  # unknown id, missing extra...: a clear error, not a trace
        raise ValueError(f"cannot make Gymnasium env {env_id!r}: {exc}") from exc
    try:
        if bounds == "auto":  # the probe gives finite bounds: any stand in for the check
            dim = int(np.prod(env.observation_space.shape))
            bounds = [[-1.0] * dim, [1.0] * dim]
        box, actions = navbot_spaces(env.observation_space, env.action_space, bounds)
        NavBrain(box, actions, copy.deepcopy(cfg), 0)  # starts the warm-up the seeds would
    finally:
        env.close()


def _seed_line(run, wall: float, best: float) -> str:
    thr = run.reward_threshold
    when = f"reached at {run.solved_at:,} env steps" if run.solved_at is not None else "not reached"
    goal = (
        f"reward threshold {thr}: {when}"
        if thr is not None
        else "no reward threshold (none in the env spec; pass --threshold)"
    )
    last = run.curve[-1]
    return (
        f"seed {run.seed}: {last['env_steps']:,} env steps ({last['episodes']} episodes), "
        f"greedy mean return {last['mean_return']:.2f} (best {best:.2f}); "
        f"{goal}; {wall:.1f} s wall, {run.cpu_seconds:.1f} s CPU"
    )


def _write_seed(folder: Path, run, wall: float, cfg: dict, task: dict, env_id: str) -> None:
    from navbot.experiments.gym_kind import plot_weights
    from navbot.io import atomic_write_json

    write_curve_csv(folder / "curve.csv", run.curve)
    summary = {**run.summary(), "wall_seconds": round(wall, 3), "config": cfg}
    if run.geometry:
        summary["geometry"] = run.geometry
        plot_weights(folder / "weights.png", run.geometry, f"{env_id} seed {run.seed}")
    summary["task"] = task  # what --resume compares
    atomic_write_json(folder / "summary.json", summary)
    print(_seed_line(run, wall, summary["best_mean_return"]))


def _seed_on_disk(folder: Path, task: dict):
    """(GymRun, wall seconds) of a seed finished in ``folder`` with the same task, or None."""
    from navbot.experiments.gym_kind import read_curve_csv
    from navbot.gym_brain import GymRun

    try:
        s = json.loads((folder / "summary.json").read_text())
        if s.get("task") != task:
            return None
        curve = read_curve_csv(folder / "curve.csv")
    except (OSError, ValueError, KeyError):
        return None
    keys = ("train_seconds", "eval_seconds", "cpu_seconds", "stats", "observation_box")
    run = GymRun(s["env_id"], s["seed"], curve, s["reward_threshold"], s["solved_at"])
    for k in keys:
        setattr(run, k, s[k])
    run.geometry = s.get("geometry", [])
    return run, s["wall_seconds"]


def _run_seeds(args, cfg: dict, bounds, out: Path) -> tuple[dict, list[int], float]:
    """Every seed's (GymRun, wall seconds), kept from disk or run now; the seeds that failed
    or (report-only) are missing; the wall seconds the kept seeds took when they ran."""
    from navbot.experiments.gym_kind import command_tasks
    from navbot.experiments.harness import run_tasks
    from navbot.gym_brain import GymRun

    seeds = list(range(args.seed, args.seed + args.seeds))
    tasks = command_tasks(
        args.env_id, seeds, steps=args.steps, eval_every=args.eval_every,
        eval_episodes=args.eval_episodes, brain=cfg, obs_bounds=bounds,
        threshold=args.threshold, stop_when_solved=args.stop_when_solved,
    )  # fmt: skip

    def folder(seed: int) -> Path:
        return out if args.seeds == 1 else out / f"seed{seed}"

    done: dict[int, tuple] = {}
    if args.resume or args.report_only:
        for _, task in tasks:
            kept = _seed_on_disk(folder(task["seed"]), task)
            if kept is not None:
                done[task["seed"]] = kept
                print(_seed_line(kept[0], kept[1], max(r["mean_return"] for r in kept[0].curve)))
    kept_wall = sum(w for _, w in done.values())
    todo = [] if args.report_only else [(t, k) for t, k in tasks if k["seed"] not in done]

    def sink(res) -> None:
        if res.ok:
            run, wall = GymRun(**res.value["run"]), res.value["wall_seconds"]
            _write_seed(folder(run.seed), run, wall, cfg, res.task, args.env_id)
            done[run.seed] = (run, wall)

    if todo:
        run_tasks(
            todo, sink, label=args.env_id, backend=args.backend, workers=args.workers,
            retries=args.retries, show_progress=not args.quiet,
        )  # fmt: skip
    return done, [s for s in seeds if s not in done], kept_wall


def run(args) -> int:
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        print(
            "navbot gym: error: Gymnasium is not installed; `pip install navbot[gym]`",
            file=sys.stderr,
        )
        return 2
    from navbot.io import atomic_write_json
    from navbot.plots import plot_curves

    if (args.resume or args.report_only) and args.out is None:
        raise ValueError("--resume / --report-only need --out DIR (an earlier run's folder)")
    overrides = parse_overrides(args.set)
    cfg = _brain_config(args.env_id, overrides)
    note = _preset_note(args.env_id, cfg, overrides)
    if note:
        print(note, file=sys.stderr)
    bounds = _parse_bounds(args.obs_bounds)
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", args.env_id)
    name = f"gym-{slug}-s{args.seed}" + (f"-x{args.seeds}" if args.seeds > 1 else "")
    out = args.out or Path("runs") / name
    if not args.report_only:
        _preflight(args.env_id, cfg, bounds)
    t_all = time.perf_counter()
    done, missing, kept_wall = _run_seeds(args, cfg, bounds, out)
    runs = [done[s][0] for s in sorted(done)]
    if not runs:
        print(f"navbot gym: no finished seed in {out}", file=sys.stderr)
        return 1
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
            "seeds": [r.seed for r in runs],
            "solved_at": [r.solved_at for r in runs],
            "steps_to_solve": solve_summary([r.solved_at for r in runs], args.steps),
            "stable_from": [r.stable_from for r in runs],
            "tail_mean_return": [round(r.tail()[0], 3) for r in runs],
            "tail_solved_fraction": [r.tail()[1] for r in runs],
            "steps_to_stay_solved": solve_summary([r.stable_from for r in runs], args.steps),
            "train_seconds": round(sum(r.train_seconds for r in runs), 3),
            "eval_seconds": round(sum(r.eval_seconds for r in runs), 3),
            # this invocation's wall time, plus what the kept seeds took when they ran
            "wall_seconds": round(time.perf_counter() - t_all + kept_wall, 3),
            "cpu_seconds": round(sum(r.cpu_seconds for r in runs), 3),
            "config": cfg,
            "eval_every": args.eval_every,
            "eval_episodes": args.eval_episodes,
        }
        if missing:
            total["missing_seeds"] = missing
        atomic_write_json(out / "summary.json", total)
        if thr is not None:
            _print_solve_lines(args, total, runs, thr)
        print(f"wrote {out / 'summary.json'}")
    print(f"wrote {out}{'/seed*' if args.seeds > 1 else ''}/curve.csv")
    print(f"wrote {png}")
    if missing:
        how = "not on disk" if args.report_only else "failed"
        print(f"navbot gym: seeds {missing} {how}", file=sys.stderr)
        return 1
    return 0
