"""The greedy policy's values: a slowly averaged (Polyak) copy of the case values.

A constant-step TD learner's values keep moving around their fixed point, and with them
the greedy policy: it is learned, then comes and goes. ``CaseBasedConfig.value_average``
(a time constant ``T`` in learning steps; 0: off) keeps ``Qbar``, an exponential moving
average of the case values ``Q``, as target networks and iterate averaging do:

- learning (TD updates, replays) and the exploring behaviour work on the raw ``Q``;
- the greedy policy reads ``Qbar``: ``act(state, explore=False)``,
  ``act_batch(..., explore=False)``, ``greedy_actions``, ``q_values`` and ``explain`` (the
  evaluation protocol's policy is the learner's own greedy policy, now this one).

Every ``EVERY`` learning steps ``Qbar += (1 - (1 - 1/h)^EVERY) (Q - Qbar)``, about a
``1/h`` share per step, with ``h = min(T, AGE_FRACTION * age)`` and ``age`` the learning
steps since the average (re)started: up to ``T`` steps it is about the uniform average of
every value since the (re)start (Polyak-Ruppert), then an exponential average over about
the last ``T``. Measured against shorter tails (``AGE_FRACTION`` 0.1-0.5) and a fixed
horizon from the start (slow early): docs/notes/issue-11.md, session 4.

A case stored since the last step enters with its raw values; a slot that LRU eviction
gave to a new case restarts there; a change the planner's change
tracking detected (an action's shift or a remap, ``navbot.learners.planning_change``)
restarts the whole average from ``Q``, so a reversed engine is not hidden behind ``T``
steps of the old values. With ``since_change``, a swap of two actions at the first shift
(swapped controls: their values swapped too) swaps the average's columns instead: the
averaged policy from before the change, relabelled, is the policy after it. Between two
steps the greedy policy never changes the average (a query stays a pure query). Saved
with the learner (``average_*`` arrays).
"""

from __future__ import annotations

import types

import numpy as np

from navbot.learners.casebase import CASE_ARRAYS, CaseArrays, make_bundle

__all__ = ["AGE_FRACTION", "EVERY", "ValueAverage"]

EVERY = 32  # learning steps between two averaging steps (cost O(cases x actions))
AGE_FRACTION = 1.0  # the horizon grows as this share of the steps since the (re)start


class ValueAverage:
    """``Qbar`` over a ``CaseBase``'s rows, with time constant ``horizon`` learning steps."""

    def __init__(self, cases, horizon: float, fraction: float = AGE_FRACTION, swap: bool = False):
        if not horizon >= 1.0:
            raise ValueError(
                f"value_average must be 0 (off) or >= 1 (learning steps), got {horizon!r}"
            )
        self.horizon = float(horizon)
        self.fraction = float(fraction)
        self.swap = bool(swap)  # a swap the planner names swaps the average's columns
        self.snap: np.ndarray | None = None  # the average when a shift began to wait
        self.snap_age = 0
        self.age = 0  # learning steps since the average (re)started
        self.Q = np.zeros((0, cases.n_actions))
        self.S = np.zeros((0, cases.dim))
        self.m = 0  # rows averaged so far; rows m..n-1 are newer cases (raw values)
        self.countdown = EVERY
        self.evicted = 0  # the case base's eviction count at the last step
        self.changes = 0.0  # the planner's shift + remap count at the last step
        self._src = None  # the case base's bundle the greedy bundle was built beside
        self._bundle = None

    @classmethod
    def of(cls, cases, config) -> ValueAverage | None:
        """The average a ``CaseBasedConfig`` asks for (None: ``value_average`` 0, off)."""
        if not config.value_average:
            return None
        return cls(cases, config.value_average, swap=config.since_change)

    # -- the averaging step -----------------------------------------------------------
    def tick(self, cases, memory=None) -> None:
        """One learning step: every EVERY steps, average (``memory``: the planner's
        ``TransitionMemory``, whose shift + remap count a new change restarts it)."""
        self.countdown -= 1
        if self.countdown > 0:
            return
        self.countdown = EVERY
        changes = memory.spread[2] + memory.spread[3] if memory is not None else 0.0
        n = cases.n
        self._fit(cases)
        if changes != self.changes:
            self._change(memory, changes)
        self._fresh(cases, n)
        self.age += EVERY
        h = max(1.0, min(self.horizon, self.fraction * self.age))
        q = self.Q[: self.m]
        q += (1.0 - (1.0 - 1.0 / h) ** EVERY) * (cases.Q[: self.m] - q)

    def _change(self, memory, changes: float) -> None:
        """A detected change: restart from Q, unless the planner named it (``swap``)."""
        kind, pair = self._named(memory, changes)
        self.changes = changes
        cols, swapped = list(pair), list(pair[::-1])
        if kind == "swap":  # two actions swapped their effects and values: so does the average
            self.Q[: self.m, cols] = self.Q[: self.m, swapped]
            return
        if kind == "snapshot" and self.snap is not None:  # the swap took the values of the
            m = self.snap.shape[0]  # shift that waited: the average takes its snapshot
            self.Q[:m] = self.snap
            self.Q[:m, cols] = self.snap[:, swapped]
            self.m, self.age = m, self.snap_age
            self.snap = None
            return
        if kind == "wait":  # a shift waits for its partner: keep the average for its swap
            self.snap, self.snap_age = self.Q[: self.m].copy(), self.age
        self.m = self.age = 0  # a detected change in the world: restart from Q

    def _named(self, memory, changes: float) -> tuple[str, tuple[int, int]]:
        """What the planner named of the change(s) since the last step (``since_change``:
        ``remap_t[N, 1:]``, when it is the only one): "swap" (at the first shift), "wait"
        (a shift waiting for its partner), "snapshot" (the partner's swap), else ""."""
        if not self.swap:
            return "", (0, 0)
        code, count = (int(v) for v in memory.remap_t[-1, 1:])
        N = memory.n_actions
        if count != changes:
            return "", (0, 0)
        if code <= -2 and changes - self.changes == 1.0:
            return "wait", divmod(-2 - code, N)
        if 0 <= code < N * N and changes - self.changes == 2.0:
            return "swap", divmod(code, N)
        if N * N <= code < 2 * N * N and changes - self.changes == 2.0:
            return "snapshot", divmod(code - N * N, N)
        return "", (0, 0)

    def _fit(self, cases) -> None:
        cap = cases.capacity
        if self.Q.shape[0] != cap:
            m = min(self.m, cap)
            Q, S = np.zeros((cap, cases.n_actions)), np.zeros((cap, cases.dim))
            Q[:m], S[:m] = self.Q[:m], self.S[:m]
            self.Q, self.S, self.m = Q, S, m
            self._bundle = None

    def _fresh(self, cases, n: int) -> None:
        """Rows the average has not seen (new cases, reused slots) take the raw values;
        afterwards rows ``0..n-1`` are all averaged."""
        m = min(self.m, n)
        moved = self._moved(cases, m)
        if moved is not None:
            self.evicted = int(cases.meta[0]["evicted"])
            self.Q[:m][moved] = cases.Q[:m][moved]
            self.S[:m][moved] = cases.S[:m][moved]
        self.Q[m:n] = cases.Q[m:n]
        self.S[m:n] = cases.S[m:n]
        self.m = n

    def _moved(self, cases, m: int):
        """Rows among the first ``m`` whose slot LRU eviction gave to another case since
        the last step (a mask), or None when nothing was evicted since."""
        if not m or int(cases.meta[0]["evicted"]) == self.evicted:
            return None
        return np.any(self.S[:m] != cases.S[:m], axis=1)

    # -- the greedy policy's view -----------------------------------------------------
    def arrays(self, cases):
        """The case base's kernel bundle with ``Q`` replaced by the averaged values (rows
        newer than the last step show their raw values; the average itself is unchanged)."""
        self._fit(cases)
        n = cases.n
        m = min(self.m, n)
        self.Q[m:n] = cases.Q[m:n]  # not averaged yet: the raw values (m stays)
        moved = self._moved(cases, m)
        if moved is not None:  # a reused slot: the raw values until the next step
            self.Q[:m][moved] = cases.Q[:m][moved]
        if self._bundle is None or self._src is not cases.arrays:
            src = types.SimpleNamespace(**{k: getattr(cases, k) for k in CASE_ARRAYS})
            src.Q = self.Q
            self._bundle = make_bundle(CaseArrays, CASE_ARRAYS, src)
            self._src = cases.arrays
        return self._bundle

    # -- persistence ------------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        m = self.m
        meta = [m, self.countdown, self.evicted, self.age]
        return {
            "q": self.Q[:m].copy(),
            "s": self.S[:m].copy(),
            "meta": np.array(meta, dtype=np.int64),
            "changes": np.array([self.changes]),
        } | (
            {}
            if self.snap is None
            else {"snap": self.snap.copy(), "snap_age": np.array([self.snap_age])}
        )

    def set_state(self, state: dict, cases) -> None:
        """Restore a saved average (``state`` without one: restart from the raw values)."""
        self._fit(cases)
        if not state:
            self.m, self.countdown, self.age = 0, EVERY, 0
            self.evicted = int(cases.meta[0]["evicted"])
            return
        try:
            q = np.asarray(state["q"], dtype=np.float64)
            s = np.asarray(state["s"], dtype=np.float64)
            meta = np.asarray(state["meta"], dtype=np.int64).reshape(-1)
            changes = float(np.asarray(state["changes"], dtype=np.float64).reshape(-1)[0])
        except KeyError as exc:
            raise ValueError(f"saved value average lacks {exc}") from exc
        m = int(meta[0]) if meta.size == 4 else -1
        if (
            not 0 <= m <= cases.n
            or q.shape != (m, cases.n_actions)
            or s.shape != (m, cases.dim)
            or not 1 <= meta[1] <= EVERY
            or meta[3] < 0
            or not (np.all(np.isfinite(q)) and np.all(np.isfinite(s)))
        ):
            raise ValueError(
                f"saved value average is malformed: q {q.shape}, s {s.shape}, meta "
                f"{meta.tolist()} (expected m <= {cases.n} rows of {cases.n_actions} values)"
            )
        self.Q[:m], self.S[:m] = q, s
        self.m, self.countdown, self.evicted, self.age = m, int(meta[1]), int(meta[2]), int(meta[3])
        self.changes = changes
        self._bundle = None
        self.snap, self.snap_age = None, 0
        if "snap" in state:  # a shift waiting for its partner (since_change)
            snap = np.asarray(state["snap"], dtype=np.float64)
            age = np.asarray(state.get("snap_age", [-1]), dtype=np.int64).reshape(-1)
            if snap.ndim != 2 or snap.shape[1] != cases.n_actions or snap.shape[0] > cases.n:
                raise ValueError(f"saved value average snap has shape {snap.shape}")
            if not np.all(np.isfinite(snap)) or age.size != 1 or age[0] < 0:
                raise ValueError("saved value average snap is malformed (non-finite or no age)")
            self.snap, self.snap_age = snap, int(age[0])
