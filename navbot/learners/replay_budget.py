"""A replay budget that follows the learning signal: many replays a tick while the values
still move, few once they have settled.

A planning learner spends ``replay`` replays on every tick (``navbot.learners.planning``).
Early on those replays are what learns a task quickly; once the greedy policy is good
they keep moving the values it stands on (CartPole's solves come and go, issue 17) and
cost most of the tick's CPU. ``CaseBasedConfig.replay_budget`` (a window ``W`` in
learning steps; 0: off) sets the tick's replays from the values' own movement:

- every ``W`` learning steps, the drift is the summed absolute change of the case values
  over the window (the cases present at its start: a new case's first values are not
  learning), per update done in it (online steps plus replays), so a budget cut does not
  by itself make the values look settled;
- ``level`` is that drift smoothed over windows (half each), ``peak`` its largest value
  so far;
- the next window's replays a tick are ``replay_min + (replay - replay_min) *
  min(1, level / (replay_settle * peak))``, rounded: the full budget while the drift is
  above ``replay_settle`` of its peak, falling linearly to ``replay_min`` as it settles,
  and back up when a change (a new region, a changed world) moves the values again.

The drift is a TD-error measure with the noise averaged out: an update moves the values
by ``alpha * delta`` spread over its active cases, and updates that only jitter a value
around its fixed point cancel within the window. Deterministic (a function of the values
and counters), bounded by the config (``replay_min`` .. ``replay``), saved with the
learner (``budget_*`` arrays). Measured: docs/notes/issue-17.md, session 7.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KEEP", "ReplayBudget"]

KEEP = 0.5  # share of the previous level kept at each window (the drift's smoothing)


class ReplayBudget:
    """The tick's replay count from the drift of a ``CaseBase``'s values, every ``every``
    learning steps, between ``low`` and ``high`` replays."""

    def __init__(self, every: int, low: int, high: int, settle: float):
        if every < 1 or not 0 <= low <= high or not 0.0 < settle <= 1.0:
            raise ValueError(
                f"replay budget needs replay_budget >= 1, 0 <= replay_min <= replay and "
                f"0 < replay_settle <= 1, got {every}, {low}, {high}, {settle}"
            )
        self.every, self.low, self.high, self.settle = int(every), int(low), int(high), settle
        self.countdown = self.every
        self.replays = self.high  # the tick's replays now
        self.seen = 0  # the memory's replay counter at the window's start
        self.level = -1.0  # smoothed drift per update (-1: no window measured yet)
        self.peak = 0.0
        self.snap = np.zeros((0, 0))  # the values at the window's start

    def tick(self, cases, memory) -> bool:
        """One learning step; at a window's end, decide the next window's replays.
        Returns True when the tick's replay count changed."""
        self.countdown -= 1
        if self.countdown > 0:
            return False
        self.countdown = self.every
        done = int(memory.meta[0]["replays"])
        n = min(self.snap.shape[0], cases.n)
        if self.snap.shape[1] == cases.n_actions and n:
            updates = max(1, done - self.seen + self.every)
            scale = max(float(np.abs(self.snap[:n]).sum()), 1e-12)
            drift = float(np.abs(cases.Q[:n] - self.snap[:n]).sum()) / scale / updates
            self.level = drift if self.level < 0 else KEEP * self.level + (1 - KEEP) * drift
            self.peak = max(self.peak, self.level)
        self.seen = done
        self.snap = cases.Q[: cases.n].copy()
        old = self.replays
        self.replays = self._count()
        return self.replays != old

    def _count(self) -> int:
        if self.level < 0 or self.peak <= 0.0:
            return self.high
        f = min(1.0, self.level / (self.settle * self.peak))
        return self.low + int(round((self.high - self.low) * f))

    # -- persistence ------------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        return {
            "meta": np.array([self.countdown, self.replays, self.seen], dtype=np.int64),
            "drift": np.array([self.level, self.peak]),
            "snap": self.snap.copy(),
        }

    def set_state(self, state: dict, cases) -> None:
        """Restore a saved budget (``state`` without one: start over at the full budget)."""
        if not state:
            self.__init__(self.every, self.low, self.high, self.settle)
            return
        try:
            meta = np.asarray(state["meta"], dtype=np.int64).reshape(-1)
            drift = np.asarray(state["drift"], dtype=np.float64).reshape(-1)
            snap = np.asarray(state["snap"], dtype=np.float64)
        except KeyError as exc:
            raise ValueError(f"saved replay budget lacks {exc}") from exc
        if (
            meta.size != 3
            or not 1 <= meta[0] <= self.every
            or not self.low <= meta[1] <= self.high
            or meta[2] < 0
            or drift.size != 2
            or not np.all(np.isfinite(drift))
            or drift[1] < 0
            or snap.ndim != 2
            or (snap.size and snap.shape[1] != cases.n_actions)
            or not np.all(np.isfinite(snap))
        ):
            raise ValueError(
                f"saved replay budget is malformed: meta {meta.tolist()}, drift "
                f"{drift.tolist()}, snap {snap.shape} (expected replays in "
                f"[{self.low}, {self.high}], rows of {cases.n_actions} finite values)"
            )
        self.countdown, self.replays, self.seen = int(meta[0]), int(meta[1]), int(meta[2])
        self.level, self.peak = float(drift[0]), float(drift[1])
        # onto fewer cases (thinning restores through here): the rows that remain
        self.snap = snap[: cases.n].copy()
