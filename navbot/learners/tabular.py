"""Fine-grained tabular Q-learning: the paper's first baseline.

The state box is cut into a uniform grid of cells; each cell holds one Q-value per action.
Epsilon-greedy exploration; the one-step Q-learning update (eq. 4). For a continuous
(Box) action space the learner acts on a uniform grid of ``action_bins`` actions per
dimension, so it can run in the same harness.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from navbot.config import check, setting
from navbot.learners.base import Learner, rng_from_state_array, rng_state_array
from navbot.spaces import Box, Discrete

__all__ = ["TabularConfig", "TabularQ"]

#: refuse tables larger than this (8 bytes an entry: 400 MB)
MAX_ENTRIES = 50_000_000


@dataclass
class TabularConfig:
    bins: int = setting(100, lo=2)
    """cells per state dimension"""
    alpha: float = setting(0.5, lo=0.0, lo_open=True, hi=1.0)
    """step size"""
    gamma: float = setting(0.99, lo=0.0, hi=1.0)
    """discount factor"""
    epsilon: float = setting(0.05, lo=0.0, hi=1.0)
    """probability of a random action while exploring"""
    q_init: float = 0.0
    """initial Q-value of every cell (0 is optimistic under -1 rewards)"""
    action_bins: int = setting(3, lo=2)
    """actions per dimension when the action space is a Box"""

    def __post_init__(self) -> None:
        check(self, "tabular")  # types and the bounds above


class TabularQ(Learner):
    name = "tabular"

    def __init__(self, observation_space: Box, action_space, config: TabularConfig, seed: int):
        super().__init__(observation_space, action_space, config, seed)
        c = config
        if isinstance(action_space, Discrete):
            self.action_grid = None
            n_actions = action_space.n
        else:
            if c.action_bins**action_space.dim > MAX_ENTRIES:
                raise ValueError(
                    f"tabular action_bins={c.action_bins} over {action_space.dim} action "
                    f"dimensions makes too many actions"
                )
            axes = [
                np.linspace(lo, hi, c.action_bins)
                for lo, hi in zip(action_space.low, action_space.high)
            ]
            self.action_grid = np.array(list(itertools.product(*axes)))
            n_actions = len(self.action_grid)
        self.n_actions = n_actions
        self.shape = (c.bins,) * observation_space.dim
        n_cells = c.bins**observation_space.dim
        if n_cells * n_actions > MAX_ENTRIES:
            raise ValueError(
                f"tabular bins={c.bins} over {observation_space.dim} state dimensions makes "
                f"{n_cells} cells x {n_actions} actions, over the {MAX_ENTRIES} entry limit; "
                f"lower bins"
            )
        self.Q = np.full((int(np.prod(self.shape)), n_actions), float(c.q_init))
        self._strides = np.array([c.bins**k for k in reversed(range(observation_space.dim))])
        self.updates = 0

    # -- indexing ---------------------------------------------------------------------
    def cells(self, states: np.ndarray) -> np.ndarray:
        box = self.observation_space
        u = (np.asarray(states, dtype=np.float64) - box.low) / box.span * self.config.bins
        i = np.clip(u.astype(np.int64), 0, self.config.bins - 1)
        return i @ self._strides

    def explain(self, state) -> dict:
        """The base explanation plus the state's cell as its one active 'case'."""
        out = super().explain(state)
        s = np.asarray(state, dtype=np.float64)
        box, bins = self.observation_space, self.config.bins
        cell = int(self.cells(s[None])[0])
        idx = np.array(np.unravel_index(cell, self.shape))
        out["case_ids"] = np.array([cell])
        out["centres"] = (box.low + (idx + 0.5) * box.span / bins)[None]
        out["weights"] = np.array([1.0])
        out["q_cases"] = out["q"][None]
        out["action_grid"] = self.action_grid
        return out

    def _index(self, action) -> int:
        if self.action_grid is None:
            return int(action)
        d = np.sum((self.action_grid - np.asarray(action, dtype=np.float64)) ** 2, axis=1)
        return int(np.argmin(d))

    def _action(self, j: int):
        return int(j) if self.action_grid is None else self.action_grid[j].copy()

    # -- the interface ----------------------------------------------------------------
    def act(self, state, explore: bool = True):
        if explore and self.rng.random() < self.config.epsilon:
            return self._action(int(self.rng.integers(self.n_actions)))
        q = self.Q[self.cells(np.asarray(state)[None])[0]]
        return self._action(int(np.argmax(q)))

    def learn(self, state, action, reward, next_state, terminal) -> float:
        i = self.cells(np.asarray(state)[None])[0]
        j = self._index(action)
        target = float(reward)
        if not terminal:
            target += self.config.gamma * float(
                np.max(self.Q[self.cells(np.asarray(next_state)[None])[0]])
            )
        delta = target - self.Q[i, j]
        self.Q[i, j] += self.config.alpha * delta
        self.updates += 1
        return float(delta)

    def q_values(self, states) -> np.ndarray:
        return self.Q[self.cells(states)]

    def greedy_actions(self, states) -> np.ndarray:
        best = np.argmax(self.q_values(states), axis=1)
        return best.astype(np.int64) if self.action_grid is None else self.action_grid[best]

    def stats(self) -> dict:
        visited = int(np.sum(np.any(self.Q != self.config.q_init, axis=1)))
        return {
            "items": int(self.Q.shape[0]),
            "visited_cells": visited,
            "bytes": int(self.Q.nbytes),
            "updates": self.updates,
        }

    def get_state(self) -> dict[str, np.ndarray]:
        return {
            "Q": self.Q.copy(),
            "updates": np.array(self.updates),
            "rng": rng_state_array(self.rng),
        }

    def set_state(self, state) -> None:
        Q = np.asarray(state["Q"], dtype=np.float64)
        if Q.shape != self.Q.shape:
            raise ValueError(f"saved Q table has shape {Q.shape}, expected {self.Q.shape}")
        self.Q = Q.copy()
        updates = np.asarray(state["updates"])
        if updates.shape != () or updates.dtype.kind not in "iu" or not 0 <= updates < 2**62:
            raise ValueError(f"saved tabular updates must be an integer >= 0, got {updates!r}")
        self.updates = int(updates)
        self.rng = rng_from_state_array(state["rng"])
