"""The interface the two (x, v) car worlds share: starts, reset, placing the car, actions.

``MountainCar`` (analytic) and ``HillWorld`` (pymunk) differ only in their physics. A
subclass sets ``x_min``, ``goal_x`` and ``v_max`` and provides ``observation_space``,
``action_space``, ``continuous``, ``np_random`` and ``amplitude``; ``_after_reset`` is the
hook for anything else a reset must clear.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CarWorld"]


class CarWorld:
    x_min: float
    goal_x: float
    v_max: float

    def sample_start(self) -> np.ndarray:
        """A learning-episode start, uniform over the state box (x < goal)."""
        x = self.np_random.uniform(self.x_min, self.goal_x)
        v = self.np_random.uniform(-self.v_max, self.v_max)
        return np.array([x, v])

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        options = dict(options or {})
        state = options.pop("state", None)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; expected 'state'")
        if state is None:
            self.state = self.sample_start()
        else:
            self.state = self.observation_space.check("reset state", state)
        self._elapsed = 0
        self._after_reset()
        return self.state.copy(), {"amplitude": self.amplitude}

    def _after_reset(self) -> None:
        pass

    def set_state(self, state) -> None:
        """Place the car at ``(x, v)``; raises if the state is outside the box."""
        self.state = self.observation_space.check("state", state)

    def check_action(self, action):
        if self.continuous:
            return self.action_space.check(
                "action", np.reshape(action, -1) if np.ndim(action) else [action]
            )
        return self.action_space.check("action", action)
