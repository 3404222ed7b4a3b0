"""Optimum solver and evaluation protocol: wall times of the full-size figures."""

from __future__ import annotations

import time

import numpy as np


def add_arguments(p) -> None:
    p.add_argument("--grid", type=int, default=1201, help="value-iteration nodes per dimension")


def run(args) -> int:
    from navbot.evaluation import evaluate_policy
    from navbot.optimum import optimum_for
    from navbot.worlds import MountainCar, velocity_heuristic

    world = MountainCar()
    summary, table = optimum_for(world, np.arange(3), shape=(args.grid, args.grid), use_cache=False)
    t0 = time.perf_counter()
    heur = evaluate_policy(world, velocity_heuristic(world))
    t_heur = time.perf_counter() - t0
    print(
        f"optimum ({args.grid}x{args.grid}): mean {summary['mean']:.2f} median "
        f"{summary['median']:.0f} max {summary['max']}; solve+eval {summary['solve_seconds']:.1f}s"
    )
    print(f"velocity heuristic: mean {heur.mean:.2f} ({heur.mean / summary['mean']:.3f}x optimum)")
    print(f"one 2500-start evaluation of the heuristic: {1000 * t_heur:.1f} ms")
    from navbot.learners import make_learner

    tab = make_learner("tabular", world.observation_space, world.action_space, {}, seed=0)
    t0 = time.perf_counter()
    res = evaluate_policy(world, tab.greedy_actions)
    t_tab = time.perf_counter() - t0
    print(
        f"one 2500-start evaluation of an untrained tabular learner (mean {res.mean:.0f} "
        f"steps, {int(res.steps.sum())} policy steps): {1000 * t_tab:.1f} ms"
    )
    return 0
