"""Tuning the A*+steering baseline's gains: a small grid, scored on fixed (start, goal) pairs.

A shipped game tunes its steering once, on the ground it was built for, and keeps the
gains; ``SteeringConfig``'s defaults are that (disc: issue 6's pillars; car: the winner of
``python -m navbot.planning.tuning --layout pillars --body car``). Re-tuning per surface is
the baseline's best case: ``tune`` picks, on the very pairs it is scored on, the grid point
with the highest success, then the lowest mean time to goal.

    python -m navbot.planning.tuning --layout ice            # disc gains on ice
    python -m navbot.planning.tuning --layout pillars --body car
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

__all__ = ["CAR_GRID", "DISC_GRID", "grid_for", "tune"]

DISC_GRID = [
    {"speed": s, "corner_slow": k} for s in (1.0, 0.75, 0.5) for k in (0.0, 1.0)
]  # fmt: skip
CAR_GRID = [
    {"heading_gain": h, "speed": s, "corner_slow": k}
    for h in (1.5, 3.0) for s in (1.0, 0.7) for k in (0.0, 1.0)
]  # fmt: skip


def grid_for(body: str) -> list[dict]:
    """The tuning grid for a body kind (``disc`` or ``car``)."""
    return CAR_GRID if body == "car" else DISC_GRID


def _score(m: dict) -> tuple[float, float]:
    return (m["success"] or 0.0, -(m["mean_time"] if m["mean_time"] is not None else 1e9))


def tune(evaluate: Callable[[dict], dict], grid: list[dict]) -> tuple[dict, dict, list]:
    """(best gains, their metrics, [(gains, metrics), ...]) over ``grid``; ``evaluate(gains)``
    returns metrics with ``success`` and ``mean_time``. Ties keep the earlier grid point."""
    if not grid:
        raise ValueError("tuning grid must not be empty")
    table = [(g, evaluate(g)) for g in grid]
    best = max(range(len(table)), key=lambda k: (_score(table[k][1]), -k))
    return table[best][0], table[best][1], table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="tune the A*+steering gains on one layout")
    ap.add_argument("--layout", default="pillars")
    ap.add_argument("--body", default="disc", choices=["disc", "car"])
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    from navbot.experiments.arena_eval import eval_pairs, evaluate
    from navbot.worlds.arena import Arena

    cfg = {"layout": args.layout, "body": args.body, "route_hint": True}
    world = Arena(cfg, seed=args.seed)
    pairs = eval_pairs(world, args.pairs, args.seed)

    def run(gains: dict) -> dict:
        return evaluate(cfg, world.layout, pairs, "astar", 8, args.seed, steering=gains)

    best, m, table = tune(run, grid_for(args.body))
    for g, r in table:
        print(
            f"{g}: success {r['success']:.3f} mean time {r['mean_time']:.2f} s "
            f"efficiency {r['efficiency']} collisions/min {r['collisions_per_min']:.2f}"
        )
    print(f"best on {args.layout} ({args.body}): {best}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
