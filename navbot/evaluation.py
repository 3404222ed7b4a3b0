"""The evaluation protocol every learner is measured with (paper, Figure 2).

The greedy policy is rolled out from the 2500 centres of a 50 x 50 grid over the state
box, all starts at once. Each start is capped at 500 steps; a start that never reaches the
goal counts the cap. The score is the mean number of steps.

A world provides ``observation_space`` (a 2-D or n-D Box) and
``batch_step(states, actions) -> (next_states, terminated)``. A policy is any batch
function ``states (n, d) -> actions (n,) or (n, k)``: a learner's ``greedy_actions``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from navbot.spaces import Box

__all__ = ["EvalResult", "grid_starts", "evaluate_policy"]

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class EvalResult:
    """Summary of one greedy evaluation; ``steps`` holds the per-start counts."""

    mean: float
    median: float
    max: int
    success: float
    n_starts: int
    cap: int
    seconds: float
    steps: np.ndarray

    def summary(self) -> dict:
        d = asdict(self)
        d.pop("steps")
        return d


def grid_starts(box: Box, n: int = 50) -> np.ndarray:
    """Centres of an ``n x n x ...`` grid over ``box``, shape ``(n**dim, dim)``."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"grid size must be an integer >= 1, got {n!r}")
    axes = [lo + (np.arange(n) + 0.5) * (hi - lo) / n for lo, hi in zip(box.low, box.high)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=1)


def evaluate_policy(
    world,
    policy: Policy,
    starts: np.ndarray | None = None,
    n_grid: int = 50,
    cap: int = 500,
) -> EvalResult:
    """Roll the batch ``policy`` out on ``world`` from every start until the goal or ``cap``."""
    if not isinstance(cap, int) or cap < 1:
        raise ValueError(f"cap must be an integer >= 1, got {cap!r}")
    t0 = time.perf_counter()
    states = grid_starts(world.observation_space, n_grid) if starts is None else starts
    states = np.array(states, dtype=np.float64)
    n = len(states)
    steps = np.full(n, cap, dtype=np.int64)
    reached = np.zeros(n, dtype=bool)
    alive = np.arange(n)
    for t in range(1, cap + 1):
        if alive.size == 0:
            break
        actions = policy(states[alive])
        nxt, done = world.batch_step(states[alive], actions)
        states[alive] = nxt
        steps[alive[done]] = t
        reached[alive[done]] = True
        alive = alive[~done]
    return EvalResult(
        mean=float(steps.mean()),
        median=float(np.median(steps)),
        max=int(steps.max()),
        success=float(np.mean(reached)),
        n_starts=n,
        cap=cap,
        seconds=time.perf_counter() - t0,
        steps=steps,
    )
