"""Train a NavBrain on the hill world (pymunk Mountain-Car), live.

In a window (default): the car learns to rock out of the valley while you watch; on screen
are the episode, the learning steps, the number of cases, the last greedy evaluation
(mean steps to the flag from an n x n grid of starts) and the greedy policy as an inset.

    python demos/hill_car.py                      # window; Esc or close to stop
    python demos/hill_car.py --headless --seconds 3000 --gif    # into runs/hill-demo/
    python demos/hill_car.py --plot-run runs/hill-2026... --out runs/hill-curve.png

``--seconds`` is simulated time (0.1 s per learning step), as in the other demos.
Headless runs draw nothing on screen and never sleep: they write PNG frames spread over
the whole run (and ``hill.gif`` with ``--gif``: clips from the start, middle and end at
the simulation's own speed), ``curve.csv`` and ``curve.png`` (greedy mean steps against
learning steps, with this world's optimum once ``navbot optimum hill`` has cached it; the
plot says so when it has not).
``--plot-run`` draws the curves of a ``navbot run scenarios/hill.toml`` folder (median and
range over seeds) against the optimum and the velocity heuristic, and writes one PNG.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

import numpy as np


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--headless", action="store_true", help="no window; write frames and a curve")
    p.add_argument(
        "--seconds", type=float, default=0.0, help="stop after this simulated time (0: no)"
    )
    p.add_argument("--steps", type=int, default=0, help="stop after this many learning steps")
    p.add_argument("--learner", default="case-based", help="the brain's learner (registry name)")
    p.add_argument(
        "--config", default="{}", help="learner config as JSON, e.g. '{\"delta_s\": 0.02}'"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-every", type=int, default=10000, help="learning steps between evals")
    p.add_argument("--eval-grid", type=int, default=20, help="n: evaluate from n x n starts")
    p.add_argument("--episode-cap", type=int, default=200, help="steps per learning episode")
    p.add_argument("--draw-every", type=int, default=3, help="window: learning steps per frame")
    p.add_argument("--fps", type=int, default=60, help="window: frames per second at most")
    p.add_argument("--frames", type=int, default=6, help="headless: PNG frames to write")
    p.add_argument("--gif", action="store_true", help="headless: also write hill.gif")
    p.add_argument("--out", default="runs/hill-demo", help="headless: output folder")
    p.add_argument("--plot-run", default=None, help="a navbot run folder: plot it to --out")
    args = p.parse_args(argv)
    if args.plot_run:
        if not args.out.endswith(".png"):
            p.error(f"--plot-run writes a PNG: --out must end in .png, got {args.out!r}")
        return args
    for name in ("eval_every", "eval_grid", "episode_cap", "draw_every", "fps"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.seconds < 0 or args.steps < 0 or args.frames < 0:
        p.error("--seconds, --steps and --frames must be >= 0")
    if args.headless and not (args.seconds or args.steps):
        p.error("--headless needs --seconds N or --steps N")
    try:
        args.config = json.loads(args.config)
    except ValueError as exc:
        p.error(f"--config must be a JSON object, got {args.config!r} ({exc})")
    if not isinstance(args.config, dict):
        p.error(f"--config must be a JSON object, got {args.config!r}")
    return args


def optimum_mean() -> float | None:
    """This world's optimum mean steps if ``navbot optimum hill`` has cached it."""
    from navbot.optimum import cache_dir

    best = None
    for path in sorted(cache_dir().glob("optimum-hill-*.json")):
        try:
            s = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if s.get("amplitude") == 1.0 and s.get("n_grid") == 50:
            if best is None or s["shape"][0] > best[0]:
                best = (s["shape"][0], float(s["mean"]))
    return best[1] if best else None


NO_OPTIMUM = "no optimum line: `navbot optimum hill` (a few minutes, once) caches it"


def plot_curve(rows: list[dict], path: Path, optimum: float | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot([r["steps"] for r in rows], [r["mean_steps"] for r in rows], "o-", label="greedy")
    if optimum:
        ax.axhline(optimum, color="k", ls="--", lw=1, label=f"optimum {optimum:.1f}")
    else:
        ax.text(0.01, 0.01, NO_OPTIMUM, transform=ax.transAxes, fontsize=7, color="gray")
    ax.set_xlabel("learning steps")
    ax.set_ylabel("mean steps to the flag")
    ax.set_title("NavBrain on the hill world")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_run(run_dir: Path, out: Path) -> None:
    """Median and min-max over seeds of a hill run's curves, with the reference lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from navbot.evaluation import evaluate_policy
    from navbot.experiments.runner import read_curve_csv
    from navbot.worlds import velocity_heuristic
    from navbot.worlds.hill import HillWorld

    files = sorted((run_dir / "curves").glob("*-seed*.csv"))
    if not files:
        raise SystemExit(f"{run_dir}: no curves/*-seed*.csv (not a navbot run folder?)")
    runs = [read_curve_csv(f) for f in files]
    xs = np.array([r["learning_steps"] for r in runs[0]])
    ys = np.array([[r["mean_steps"] for r in rows] for rows in runs if len(rows) == len(xs)])
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ax.fill_between(xs, ys.min(0), ys.max(0), alpha=0.25, label=f"min-max, {len(ys)} seeds")
    ax.plot(xs, np.median(ys, 0), "o-", label="case-based, median")
    opt = optimum_mean()
    if opt:
        ax.axhline(opt, color="k", ls="--", lw=1, label=f"optimum {opt:.1f}")
        ax.axhline(1.15 * opt, color="k", ls=":", lw=1, label=f"1.15 x optimum {1.15 * opt:.1f}")
    else:
        ax.text(0.01, 0.01, NO_OPTIMUM, transform=ax.transAxes, fontsize=7, color="gray")
    world = HillWorld()
    heur = evaluate_policy(world, velocity_heuristic(world)).mean
    ax.axhline(heur, color="tab:red", ls="-.", lw=1, label=f"velocity heuristic {heur:.1f}")
    ax.set_ylim(40, 200)
    ax.set_xlabel("learning steps")
    ax.set_ylabel("greedy mean steps to the flag (2500 starts)")
    ax.set_title("Hill world (pymunk): case-based learner")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    print(f"wrote {out}")


def _horizon(args: argparse.Namespace, control_dt: float) -> int | None:
    """The run's length in steps: --steps, or --seconds of simulated time, whichever ends first."""
    limits = [n for n in (args.steps, round(args.seconds / control_dt)) if n]
    return min(limits) if limits else None


class _Frames:
    """What a headless run keeps: PNG frames spread over the whole run, GIF clips, the curve."""

    def __init__(self, args: argparse.Namespace, view, horizon: int | None, control_dt: float):
        from navbot.render.view import gif_clips

        self.view, self.out, self.limit = view, Path(args.out), args.frames
        self.every = max(1, horizon // args.frames) if args.frames and horizon else None
        self.keep_gif, self.gif_fps = (
            gif_clips(horizon, control_dt) if args.gif and horizon else (None, 1)
        )
        self.gif: list[np.ndarray] = []
        self.saved: list[str] = []

    def due(self, steps: int) -> tuple[bool, bool]:
        """Whether this step's frame is a PNG frame, a GIF frame."""
        png = bool(self.every) and steps % self.every == 0 and len(self.saved) < self.limit
        return png, self.keep_gif is not None and self.keep_gif(steps - 1)

    def keep(self, steps: int, frame, png: bool, gif: bool) -> None:
        if gif:
            self.gif.append(frame)
        if png:
            self.saved.append(str(self.view.save_png(self.out / f"frame_{steps:07d}.png")))

    def finish(self, rows: list[dict]) -> None:
        from navbot.render.view import save_gif

        self.saved.append(str(self.view.save_png(self.out / "final.png")))
        with open(self.out / "curve.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        plot_curve(rows, self.out / "curve.png", optimum_mean())
        if self.gif:
            save_gif(self.gif, self.out / "hill.gif", fps=self.gif_fps)
        print(f"wrote {len(self.saved)} frames, curve.csv and curve.png to {self.out}")


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.plot_run:
        plot_run(Path(args.plot_run), Path(args.out))
        return 0
    if args.headless:
        os.environ["SDL_VIDEODRIVER"] = "dummy"
    from navbot.brain import NavBrain
    from navbot.evaluation import evaluate_policy
    from navbot.render.hill_view import HillView
    from navbot.worlds.hill import CONTROL_DT, HillWorld

    world = HillWorld(max_episode_steps=args.episode_cap)
    brain = NavBrain(
        world.observation_space,
        world.action_space,
        {"learner": args.learner, "learner_config": args.config},
        seed=args.seed,
    )
    out = Path(args.out)
    if args.headless:
        out.mkdir(parents=True, exist_ok=True)
    view = HillView(render_mode="rgb_array" if args.headless else "human", fps=args.fps)
    policy = brain.learner.greedy_actions
    rows: list[dict] = []
    t0 = time.perf_counter()

    def evaluate(steps: int, episodes: int) -> None:
        res = evaluate_policy(world, policy, n_grid=args.eval_grid)
        rows.append(
            {
                "steps": steps,
                "episodes": episodes,
                "mean_steps": res.mean,
                "success": res.success,
                "cases": brain.stats()["cases"],
                "wall_seconds": round(time.perf_counter() - t0, 2),
            }
        )
        print(
            f"steps {steps:7d}  episodes {episodes:5d}  greedy mean {res.mean:6.1f} "
            f"({100 * res.success:.0f}% reach)  cases {rows[-1]['cases']}",
            flush=True,
        )

    def lines(episode: int, steps: int) -> list[str]:
        last = rows[-1] if rows else None
        greedy = f"{last['mean_steps']:.1f} ({args.eval_grid}x{args.eval_grid})" if last else "-"
        return [
            f"episode {episode}   steps {steps}",
            f"cases {brain.stats()['cases']}",
            f"greedy mean steps {greedy}",
        ]

    horizon = _horizon(args, CONTROL_DT)
    frames = _Frames(args, view, horizon, CONTROL_DT) if args.headless else None
    rng_seed = np.random.SeedSequence(args.seed).generate_state(1)[0]
    obs, _ = world.reset(seed=int(rng_seed))
    evaluate(0, 0)
    steps = episodes = 0
    while True:
        a = brain.act(obs)
        obs2, r, term, trunc, _ = world.step(a)
        brain.reward(r, terminal=term, truncated=trunc, final_obs=obs2 if trunc else None)
        steps += 1
        obs = obs2
        if frames is None and steps % args.draw_every == 0:
            view.draw(world, policy=policy, lines=lines(episodes, steps))
            if view.closed:
                break
        png, gif = frames.due(steps) if frames is not None else (False, False)
        if png or gif:
            frame = view.draw(world, policy=policy, lines=lines(episodes, steps))
            frames.keep(steps, frame, png, gif)
        if term or trunc:
            episodes += 1
            obs, _ = world.reset()
        if steps % args.eval_every == 0:
            evaluate(steps, episodes)
        if horizon and steps >= horizon:
            break
    if not rows or rows[-1]["steps"] != steps:
        evaluate(steps, episodes)
    view.draw(world, policy=policy, lines=lines(episodes, steps))
    if frames is not None:
        frames.finish(rows)
    view.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
