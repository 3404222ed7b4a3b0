"""A step size that falls as the greedy policy stops changing on the states it visits.

A constant step keeps the case values moving around their fixed point, and the greedy
policy with them: CartPole's solves come and go (issue 17). A step that decays per case
(by its own visits) slows exactly the cases whose values must still change when the
policy does (session 5's prototype), so this rule looks at the policy as a whole.
``CaseBasedConfig.alpha_agree`` (a window ``W`` in learning steps; 0: off):

- the learner keeps ``SAMPLE`` of the states it learned from in each window (one every
  ``W / SAMPLE`` steps) and, at the window's end, their greedy actions (from the averaged
  values with value_average, which the evaluation's greedy policy reads; else the raw);
- at the next window's end it asks again: the share of those states whose greedy action
  changed is the window's flip rate; ``level`` smooths it over windows (half each);
- the step is ``alpha * max(alpha_floor, min(1, level / alpha_flips))``: the full step
  while at least ``alpha_flips`` of the greedy actions change per window, falling
  linearly to ``alpha_floor * alpha`` as the policy stands, and back up when it moves.

Deterministic (greedy queries do not change the learner), bounded by the config, saved
with the learner (``agree_*`` arrays). Measured: docs/notes/issue-17.md, session 7.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KEEP", "SAMPLE", "PolicyAgreement"]

SAMPLE = 256  # states sampled per window
KEEP = 0.5  # share of the previous level kept at each window


class PolicyAgreement:
    """The step-size factor from the greedy policy's flip rate on sampled visited states,
    every ``every`` learning steps, between ``floor`` and 1."""

    def __init__(self, every: int, floor: float, flips: float, dim: int):
        if every < SAMPLE or not 0.0 < floor <= 1.0 or not 0.0 < flips <= 1.0:
            raise ValueError(
                f"alpha_agree needs a window >= {SAMPLE} learning steps, 0 < alpha_floor <= 1 "
                f"and 0 < alpha_flips <= 1, got {every}, {floor}, {flips}"
            )
        self.every, self.floor, self.flips = int(every), float(floor), float(flips)
        self.stride = self.every // SAMPLE
        self.t = 0  # learning steps into the window
        self.ring = np.zeros((SAMPLE, dim))  # this window's sampled states
        self.probe = np.zeros((0, dim))  # last window's, asked again at this one's end
        self.actions = np.zeros(0, dtype=np.int64)  # their greedy actions then
        self.level = -1.0  # smoothed flip rate (-1: none measured yet)
        self.factor = 1.0

    def tick(self, L, s: np.ndarray) -> bool:
        """One learning step at state ``s`` of learner ``L``; at a window's end, a new
        factor. Returns True at a window's end (its greedy queries used the learner's
        scratch, so a greedy action computed before them must be computed again)."""
        t = self.t
        if t % self.stride == 0 and t // self.stride < SAMPLE:
            self.ring[t // self.stride] = s
        self.t = t + 1
        if self.t < self.every:
            return False
        self.t = 0
        if self.actions.size:
            now = L._greedy(self.probe, None, True)[0]
            flips = float(np.mean(now != self.actions))
            self.level = flips if self.level < 0 else KEEP * self.level + (1 - KEEP) * flips
        self.probe = self.ring.copy()
        self.actions = L._greedy(self.probe, None, True)[0].copy()
        if self.level >= 0:
            self.factor = max(self.floor, min(1.0, self.level / self.flips))
        return True

    # -- persistence ------------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        return {
            "t": np.array([self.t], dtype=np.int64),
            "ring": self.ring.copy(),
            "probe": self.probe.copy(),
            "actions": self.actions.copy(),
            "level": np.array([self.level, self.factor]),
        }

    def set_state(self, state: dict, n_actions: int) -> None:
        """Restore a saved rule (``state`` without one: start over at the full step)."""
        dim = self.ring.shape[1]
        if not state:
            self.__init__(self.every, self.floor, self.flips, dim)
            return
        try:
            t = int(np.asarray(state["t"], dtype=np.int64).reshape(-1)[0])
            ring = np.asarray(state["ring"], dtype=np.float64)
            probe = np.asarray(state["probe"], dtype=np.float64)
            actions = np.asarray(state["actions"], dtype=np.int64).reshape(-1)
            level, factor = (float(x) for x in np.asarray(state["level"]).reshape(-1)[:2])
        except (KeyError, IndexError, ValueError) as exc:
            raise ValueError(f"saved policy agreement is malformed or incomplete: {exc}") from exc
        if (
            not 0 <= t < self.every
            or ring.shape != (SAMPLE, dim)
            or probe.shape not in ((0, dim), (SAMPLE, dim))
            or actions.shape != (probe.shape[0],)
            or np.any(actions < 0)
            or np.any(actions >= n_actions)
            or not (np.all(np.isfinite(ring)) and np.all(np.isfinite(probe)))
            or not (level == -1.0 or 0.0 <= level <= 1.0)
            or not self.floor <= factor <= 1.0
        ):
            raise ValueError(
                f"saved policy agreement is malformed: t {t}, ring {ring.shape}, probe "
                f"{probe.shape}, actions {actions.shape}, level {level}, factor {factor}"
            )
        self.t, self.ring, self.probe, self.actions = t, ring.copy(), probe.copy(), actions.copy()
        self.level, self.factor = level, factor
