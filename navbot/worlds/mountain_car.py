"""Mountain-Car (Moore 1990) with the navbot protocol of the paper's experiments.

Observation
    ``(x, v)``: position in [-1.2, 0.5], velocity in [-0.07, 0.07].
Action
    Discrete: ``0, 1, 2`` meaning engine push ``-1, 0, +1``.
    Continuous: a shape-(1,) array in [-1, 1], the push itself.
Dynamics
    ``v' = clip(v + 0.001 * push * A - 0.0025 * cos(3 x), -0.07, 0.07)``
    ``x' = clip(x + v', -1.2, 0.5)``; at the left wall ``x' == -1.2`` the velocity is zeroed.
    ``A`` is the engine amplitude, a live attribute (reversal: A < 0; drift: A varies).
Reward
    -1 per step.
Start
    Uniform over x in [-1.2, 0.5), v in [-0.07, 0.07] (a learning episode), or any given
    state through ``reset(options={"state": (x, v)})``.
End
    Terminated when ``x' >= 0.5`` (the goal); truncated after ``max_episode_steps``
    (200 in the paper's learning episodes).
"""

from __future__ import annotations

import numpy as np

from navbot.spaces import Box, Discrete, check_array
from navbot.worlds.car import CarWorld

__all__ = ["MountainCar", "velocity_heuristic"]

X_MIN, X_MAX = -1.2, 0.5
V_MAX = 0.07
GOAL_X = 0.5
FORCE = 0.001
GRAVITY = 0.0025


class MountainCar(CarWorld):
    """The analytic Mountain-Car world, with a single-step and a vectorized interface."""

    name = "mountain-car"
    x_min, goal_x, v_max = X_MIN, GOAL_X, V_MAX
    observation_space = Box(np.array([X_MIN, -V_MAX]), np.array([X_MAX, V_MAX]), ("x", "v"))

    def __init__(
        self, continuous: bool = False, amplitude: float = 1.0, max_episode_steps: int = 200
    ):
        if not isinstance(max_episode_steps, int) or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps}")
        self.continuous = bool(continuous)
        self.action_space: Box | Discrete = (
            Box(np.array([-1.0]), np.array([1.0]), ("push",))
            if continuous
            else Discrete(3, (-1.0, 0.0, 1.0))
        )
        self.amplitude = float(check_array("amplitude", amplitude, ()))
        self.max_episode_steps = max_episode_steps
        self.np_random = np.random.default_rng()
        self.state = np.zeros(2)
        self._elapsed = 0

    # -- the physics, vectorized ------------------------------------------------------
    def pushes(self, actions) -> np.ndarray:
        """Engine pushes in [-1, 1] for a batch of actions (indices or continuous values)."""
        if self.continuous:
            a = np.asarray(actions, dtype=np.float64).reshape(-1)
            return np.clip(a, -1.0, 1.0)
        return np.asarray(actions, dtype=np.int64).reshape(-1) - 1.0

    def batch_step(self, states: np.ndarray, actions) -> tuple[np.ndarray, np.ndarray]:
        """Advance many states one step: returns ``(next_states, terminated)``."""
        states = np.asarray(states, dtype=np.float64)
        push = self.pushes(actions)
        x, v = states[:, 0], states[:, 1]
        v2 = np.clip(v + FORCE * push * self.amplitude - GRAVITY * np.cos(3.0 * x), -V_MAX, V_MAX)
        x2 = np.clip(x + v2, X_MIN, X_MAX)
        v2 = np.where(x2 <= X_MIN, 0.0, v2)
        return np.stack([x2, v2], axis=1), x2 >= GOAL_X

    # -- the Gymnasium-shaped interface ----------------------------------------------
    def step(self, action):
        action = self.check_action(action)
        nxt, term = self.batch_step(
            self.state[None, :], [action] if not self.continuous else action[None, :]
        )
        self.state = nxt[0]
        self._elapsed += 1
        terminated = bool(term[0])
        truncated = (not terminated) and self._elapsed >= self.max_episode_steps
        return self.state.copy(), -1.0, terminated, truncated, {"amplitude": self.amplitude}


def velocity_heuristic(world: MountainCar):
    """The one-line reference policy: push in the direction of the velocity.

    Returns a batch policy ``states -> actions`` in the world's action format.
    """

    def policy(states: np.ndarray) -> np.ndarray:
        push = np.where(np.asarray(states)[:, 1] >= 0.0, 1.0, -1.0)
        push = push * np.sign(world.amplitude or 1.0)
        if world.continuous:
            return push[:, None]
        return (push + 1).astype(np.int64)

    return policy
