"""Hill world (pymunk) control steps per second, as a ratio to analytic Mountain-Car.

Measured side by side in one run, interleaved (A, B, A, B, ...) so that a busy machine
slows both alike; CPU time of this process (``time.process_time``) is used, which other
processes on the machine do not inflate. Three workloads:

- ``step``: one car, ``world.step(a)`` with resets (what a learning episode costs);
- ``batch``: ``batch_step`` on the 2500 evaluation starts (what evaluation costs);
- ``eval``: one full 2500-start evaluation of the velocity heuristic.

It also prints the heuristic's scores and the hill's calibration figures (full throttle
from the valley, coasting period).
"""

from __future__ import annotations

import time

import numpy as np


def add_arguments(p) -> None:
    p.add_argument("--steps", type=int, default=2000, help="single-car steps per repeat")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats per workload")


def _single(world, n: int, actions: np.ndarray) -> float:
    world.reset(seed=0)
    t0 = time.process_time()
    for k in range(n):
        _, _, term, trunc, _ = world.step(int(actions[k]))
        if term or trunc:
            world.reset()
    return time.process_time() - t0


def _batch(world, starts: np.ndarray, actions: np.ndarray) -> float:
    t0 = time.process_time()
    world.batch_step(starts, actions)
    return time.process_time() - t0


def _eval(world) -> tuple[float, float, object]:
    from navbot.evaluation import evaluate_policy
    from navbot.worlds import velocity_heuristic

    t0 = time.process_time()
    res = evaluate_policy(world, velocity_heuristic(world))
    return time.process_time() - t0, float(res.steps.sum()), res


def calibration() -> dict:
    """Full throttle from rest in the valley, and the coasting period there."""
    from navbot.worlds.hill import TRACK_SCALE, HillWorld

    valley = -np.pi / 6 * TRACK_SCALE
    world = HillWorld()
    world.reset(options={"state": (valley, 0.0)})
    xs = [world.step(2)[0][0] for _ in range(300)]
    world.reset(options={"state": (valley + 1.0, 0.0)})
    coast = np.array([world.step(1)[0][0] for _ in range(300)])
    up = np.flatnonzero((coast[1:] > valley) & (coast[:-1] <= valley))
    return {"throttle_max_x": max(xs), "period_steps": float(np.mean(np.diff(up)))}


def run(args) -> int:
    from navbot.evaluation import grid_starts
    from navbot.worlds import MountainCar
    from navbot.worlds.hill import HillWorld

    if args.steps < 1 or args.repeats < 1:
        raise ValueError(f"--steps and --repeats must be >= 1, got {args.steps}, {args.repeats}")
    worlds = {"mountain-car": MountainCar(), "hill": HillWorld()}
    rng = np.random.default_rng(0)
    acts = rng.integers(0, 3, args.steps)
    starts = grid_starts(worlds["hill"].observation_space, 50)
    b_acts = rng.integers(0, 3, len(starts))
    mc_starts = grid_starts(worlds["mountain-car"].observation_space, 50)
    for w in worlds.values():  # warm-up: lanes built, caches filled
        _single(w, 50, acts)
    worlds["hill"].batch_step(starts, b_acts)
    heuristic = {}
    t = {k: {"step": 0.0, "batch": 0.0, "eval": 0.0, "eval_steps": 0.0} for k in worlds}
    for _ in range(args.repeats):
        for name, w in worlds.items():
            t[name]["step"] += _single(w, args.steps, acts)
            t[name]["batch"] += _batch(w, starts if name == "hill" else mc_starts, b_acts)
            secs, n_steps, res = _eval(w)
            heuristic[name] = res
            t[name]["eval"] += secs
            t[name]["eval_steps"] += n_steps
    n_step = args.steps * args.repeats
    n_batch = len(starts) * args.repeats
    print(f"hill vs mountain-car, CPU time, {args.repeats} interleaved repeats")
    print(f"{'workload':<34}{'mountain-car':>14}{'hill':>12}{'hill/MC':>10}")
    rows = [
        ("step() [steps/s]", n_step / t["mountain-car"]["step"], n_step / t["hill"]["step"]),
        (
            "batch_step x2500 [car-steps/s]",
            n_batch / t["mountain-car"]["batch"],
            n_batch / t["hill"]["batch"],
        ),
        (
            "heuristic eval [car-steps/s]",
            t["mountain-car"]["eval_steps"] / t["mountain-car"]["eval"],
            t["hill"]["eval_steps"] / t["hill"]["eval"],
        ),
    ]
    for label, mc, hill in rows:
        print(f"{label:<34}{mc:>14,.0f}{hill:>12,.0f}{hill / mc:>10.4f}")
    per_eval = t["hill"]["eval"] / args.repeats
    print(f"one 2500-start heuristic evaluation on the hill: {per_eval:.2f} s CPU")
    for name, res in heuristic.items():
        print(
            f"velocity heuristic on {name}: mean {res.mean:.2f} median {res.median:.0f} "
            f"max {res.max} success {100 * res.success:.1f}%"
        )
    cal = calibration()
    print(
        f"hill calibration: full throttle from rest in the valley reaches at most "
        f"x = {cal['throttle_max_x']:.2f} m (goal 6.0 m); coasting period "
        f"{cal['period_steps']:.1f} control steps"
    )
    return 0
