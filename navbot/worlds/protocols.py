"""What the harness, NavBrain drivers and the Gymnasium adapter expect of a world.

Two shapes, declared as protocols (a world does not inherit them; ``isinstance`` checks the
methods are there):

- ``SingleAgentWorld``: one agent, episodes (Mountain-Car, the hill). ``reset`` returns
  ``(obs, info)``, ``step(action)`` returns ``(obs, reward, terminated, truncated, info)``
  as in Gymnasium; ``batch_step(states, actions)`` advances many independent states at once
  (the evaluation protocol).
- ``MultiAgentWorld``: many bots in one continuous game (the arena). ``reset`` returns the
  ``(n, d)`` observations, ``step(actions)`` takes ``(n, k)`` actions and returns arrays
  ``(obs, rewards, terminated, truncated, info)``; there are no episodes, a reached goal
  is a new goal.

A world never builds a view: a caller that draws attaches one (``navbot.render``).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["SingleAgentWorld", "MultiAgentWorld"]


@runtime_checkable
class SingleAgentWorld(Protocol):
    observation_space: Any
    action_space: Any

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple: ...

    def step(self, action) -> tuple: ...

    def batch_step(self, states: np.ndarray, actions) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class MultiAgentWorld(Protocol):
    observation_space: Any
    action_space: Any

    def reset(self, seed: int | None = None) -> np.ndarray: ...

    def observe(self, idx: list[int] | None = None) -> np.ndarray: ...

    def step(self, actions) -> tuple: ...
