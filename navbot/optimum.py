"""The physical limit: minimum-time policies by value iteration on a fine grid.

``solve_min_time`` works for any world with a box ``observation_space`` and a vectorized
``batch_step(states, actions) -> (next_states, terminated)``. The transition model is
sampled once: every grid node is stepped with every action, and the next state's value is
read back by multilinear interpolation between grid nodes. Each step costs 1, reaching the
goal ends the sum; no discount. The greedy policy of the converged table is then rolled out
on the world's own dynamics with the evaluation protocol. For Mountain-Car at 1201 x 1201
this reproduces the reference figure (mean 49.2 steps from the 2500 starts).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from navbot.evaluation import EvalResult, evaluate_policy
from navbot.io import atomic_write_json, atomic_write_npz

__all__ = ["ValueTable", "solve_min_time", "optimum_for", "cache_dir"]


def cache_dir() -> Path:
    """Where optimum results are cached: ``$NAVBOT_CACHE`` or ``~/.cache/navbot``."""
    return Path(os.environ.get("NAVBOT_CACHE", Path.home() / ".cache" / "navbot"))


def _corners(low, high, shape, pts):
    """Flat indices and weights of the 2**d grid nodes around each point (clamped)."""
    d = len(shape)
    shape_a = np.asarray(shape)
    u = (pts - low) / (high - low) * (shape_a - 1)
    u = np.clip(u, 0.0, shape_a - 1)
    i0 = np.minimum(np.floor(u).astype(np.int64), shape_a - 2)
    f = u - i0
    strides = np.array([int(np.prod(shape[k + 1 :])) for k in range(d)])
    n_c = 1 << d
    idx = np.zeros((len(pts), n_c), dtype=np.int64)
    w = np.ones((len(pts), n_c))
    for c in range(n_c):
        for k in range(d):
            bit = (c >> k) & 1
            idx[:, c] += (i0[:, k] + bit) * strides[k]
            w[:, c] *= f[:, k] if bit else 1.0 - f[:, k]
    return idx, w


@dataclass
class ValueTable:
    """Cost-to-go ``V`` on a regular grid, with its greedy policy over a discrete action set."""

    low: np.ndarray
    high: np.ndarray
    shape: tuple[int, ...]
    V: np.ndarray
    actions: np.ndarray
    iterations: int

    def value(self, states: np.ndarray) -> np.ndarray:
        idx, w = _corners(self.low, self.high, self.shape, np.asarray(states, dtype=np.float64))
        return np.sum(self.V.reshape(-1)[idx] * w, axis=1)

    def greedy(self, world):
        """Batch policy: the action minimising ``1 + V(next)`` (0 after the goal)."""

        def policy(states: np.ndarray) -> np.ndarray:
            costs = []
            for a in self.actions:
                batch = (
                    np.repeat(a[None], len(states), axis=0) if a.ndim else np.full(len(states), a)
                )
                nxt, term = world.batch_step(states, batch)
                costs.append(1.0 + np.where(term, 0.0, self.value(nxt)))
            best = np.argmin(np.stack(costs, axis=1), axis=1)
            return self.actions[best]

        return policy


def solve_min_time(
    world,
    actions,
    shape: tuple[int, ...] = (1201, 1201),
    max_iter: int = 5000,
    tol: float = 1e-6,
    progress=None,
) -> ValueTable:
    """Value iteration for the minimum-time problem of ``world`` over ``actions``."""
    box = world.observation_space
    if len(shape) != box.dim or any((not isinstance(s, int)) or s < 2 for s in shape):
        raise ValueError(f"grid shape must be {box.dim} integers >= 2, got {shape!r}")
    actions = np.asarray(actions)
    axes = [np.linspace(lo, hi, s) for lo, hi, s in zip(box.low, box.high, shape)]
    nodes = np.stack([m.reshape(-1) for m in np.meshgrid(*axes, indexing="ij")], axis=1)
    model = []
    for a in actions:
        batch = np.repeat(a[None], len(nodes), axis=0) if a.ndim else np.full(len(nodes), a)
        nxt, term = world.batch_step(nodes, batch)
        idx, w = _corners(box.low, box.high, shape, nxt)
        w[term] = 0.0
        model.append((idx, w))
    V = np.zeros(len(nodes))
    it = 0
    for it in range(1, max_iter + 1):
        V_new = np.min(np.stack([1.0 + np.sum(V[idx] * w, axis=1) for idx, w in model]), axis=0)
        change = float(np.max(np.abs(V_new - V)))
        V = V_new
        if progress is not None and it % 20 == 0:
            progress(it, change)
        if change < tol:
            break
    return ValueTable(box.low.copy(), box.high.copy(), tuple(shape), V.reshape(shape), actions, it)


def optimum_for(
    world,
    actions,
    shape: tuple[int, ...] = (1201, 1201),
    n_grid: int = 50,
    cap: int = 500,
    use_cache: bool = True,
    key_extra: dict | None = None,
    progress=None,
) -> tuple[dict, ValueTable | None]:
    """Solve (or load from cache) the optimum of ``world`` and evaluate it with the protocol.

    Returns the summary dict (mean, median, max, ...) and the value table (None when the
    summary came from the cache).
    """
    key = {
        "world": getattr(world, "name", type(world).__name__),
        "amplitude": float(getattr(world, "amplitude", 1.0)),
        "shape": list(shape),
        "actions": np.asarray(actions).tolist(),
        "n_grid": n_grid,
        "cap": cap,
        **(key_extra or {}),
    }
    digest = hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    path = cache_dir() / f"optimum-{key['world']}-{digest}.json"
    if use_cache and path.exists():
        return json.loads(path.read_text()), None
    t0 = time.perf_counter()
    table = solve_min_time(world, actions, shape, progress=progress)
    result: EvalResult = evaluate_policy(world, table.greedy(world), n_grid=n_grid, cap=cap)
    summary = {
        **key,
        **result.summary(),
        "iterations": table.iterations,
        "solve_seconds": time.perf_counter() - t0,
        "cache_file": str(path),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, summary)
    atomic_write_npz(path.with_suffix(".npz"), V=table.V, low=table.low, high=table.high)
    return summary, table
