"""``navbot train WORLD --learner NAME``: one learning curve, written as CSV and PNG."""

from __future__ import annotations

import sys
from pathlib import Path

from navbot.commands.common import parse_overrides, positive_int, write_rows_csv


def register(sub) -> None:
    from navbot.learners import LEARNERS
    from navbot.worlds import WORLDS

    p = sub.add_parser("train", help="train one learner on one world and write its curve")
    p.add_argument(
        "world",
        choices=sorted(WORLDS),
        metavar="WORLD",
        help=f"the world to learn in: {', '.join(sorted(WORLDS))}",
    )
    p.add_argument(
        "--learner",
        choices=sorted(LEARNERS),
        default="case-based",
        help="learner (registry name): the paper's case-based one, or a baseline",
    )
    p.add_argument("--steps", type=positive_int, default=100_000, help="learning steps")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same curve)")
    p.add_argument(
        "--eval-every",
        type=positive_int,
        default=5000,
        help="learning steps between greedy evaluations",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="learner config override, repeatable (e.g. --set alpha=0.3)",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="output folder (default: runs/train-WORLD-...)"
    )
    p.set_defaults(func=run)


def write_curve_csv(path: Path, curve: list[dict]) -> None:
    from navbot.experiments.runner import CSV_FIELDS as FIELDS

    write_rows_csv(path, curve, FIELDS)


def run(args) -> int:
    from navbot.experiments.loop import train_run
    from navbot.learners import make_learner
    from navbot.plots import plot_curves
    from navbot.progress import Progress
    from navbot.warmup import warmup
    from navbot.worlds import make_world

    warmup(verbose=True)  # says so when it compiles (once), instead of a silent stall
    world = make_world(args.world)
    learner = make_learner(
        args.learner,
        world.observation_space,
        world.action_space,
        parse_overrides(args.set),
        seed=args.seed,
    )
    out = args.out or Path("runs") / f"train-{args.world}-{args.learner}-s{args.seed}"
    progress = Progress(args.steps, label=f"{args.learner} seed {args.seed}")
    curve = train_run(world, learner, args.steps, args.eval_every, args.seed, progress=progress)
    progress.close(mean=f"{curve[-1]['mean_steps']:.1f}")
    optimum = None
    try:
        from navbot.commands.optimum import optimum_summary

        if args.world == "mountain-car":
            optimum = optimum_summary("mountain-car", verbose=False)["mean"]
    except Exception as exc:  # the curve is still worth writing
        print(f"(optimum unavailable: {exc})", file=sys.stderr)
    csv_path = out / "curve.csv"
    write_curve_csv(csv_path, curve)
    png = plot_curves(
        out / "curve.png",
        {args.learner: [curve]},
        optimum=optimum,
        title=f"{args.learner} on {args.world}, seed {args.seed}",
    )
    last = curve[-1]
    print(
        f"after {last['learning_steps']} learning steps ({last['episodes']} episodes): "
        f"greedy mean {last['mean_steps']:.2f} steps, success {100 * last['success']:.1f}%"
    )
    print(f"wrote {csv_path}")
    print(f"wrote {png}")
    return 0
