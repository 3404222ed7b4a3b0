"""Planning over the case base: a memory of real transitions per case and action, replayed.

The model is non-parametric: for each case ``c`` (the nearest active case of the state
where a transition started) and each grid action ``j`` (the nearest grid point of the
action taken) the memory keeps the ``memory`` most recent real transitions
``(s, a, r, s', terminal)``. Planning replays remembered transitions through the same TD
update the learner applies online (no new cases, no tick). Because the replayed
transitions are real, there is no model bias at the case centres (a mean displacement
applied at the centre biases the value where the dynamics curve); because the memory is
per case and action, a change of the world is forgotten locally, after ``memory`` visits
of that case and action, not after a whole global buffer has been flushed.

Each tick, after the online update, the tick's planning budget is spent on
- ``recent`` replays of the previous transitions of the current trajectory, newest
  first (a backward sweep: the new value at s_t flows to s_{t-1}, s_{t-2}, ...), then
- ``replay - recent`` replays drawn uniformly from all remembered transitions (the
  learner's own seeded splitmix64 stream, saved with the memory, so runs repeat bit for
  bit).

Change tracking (``navbot.learners.planning_change``): a new transition that disagrees
with its slot's remembered ones (``surprise`` times the world's typical within-slot
mismatch, learned as it plays; or the terminal flag; or a reward farther than
``surprise_reward``) drops the stale entries; a change that one action's surprises show
everywhere alike shifts that action's older entries (``shift_min``); two actions that
swapped their effects swap their values (``remap``).

The memory is sized with the case base's capacity (``cases * N * memory`` entries) and
grows with it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import structref

from navbot.learners.casebase import make_bundle
from navbot.learners.planning_change import (
    AGE_EVERY,
    SHIFT_KEEP,
    SURPRISE_RING,
    _compare,
    _decay_shift,
    _drop,
    _maybe_shift,
    _retire_aged,
)

__all__ = [
    "MEMORY_META_DTYPE",
    "MemoryArrays",
    "PlanParams",
    "TransitionMemory",
    "check_budget",
    "spend_budget",
    "with_replays",
]


class PlanParams(NamedTuple):
    """The planner's constants as the kernels see them."""

    memory: int
    """transitions remembered per case and grid action (the newest replace the oldest)"""
    replay: int
    """replays per tick (the tick's planning budget)"""
    recent: int
    """of those, replays of the current trajectory's previous transitions, newest first"""
    surprise2: float
    """squared displacement mismatch (normalized units) that drops stale entries; 0: off"""
    surprise_reward: float
    """reward mismatch that drops stale entries; 0: off"""
    surprise_case: bool
    """a surprise drops the entries of every action of the case, not only this action's"""
    shift_min: int
    """surprises of one action (decaying count) that, when they are most of its
    comparisons and agree on one displacement, shift its older entries; 0: never"""
    remap: bool
    """a shifted action that now does what another one did takes that one's values"""
    work: int = 0
    """the tick's replays stop once they have read this many case rows (both active sets
    of each replay, plus the cases a cache miss's queries scanned); 0: no bound"""
    bonus: float = 0.0
    """Dyna-Q+ optimism: a replayed reward gains bonus * sqrt(transitions remembered since
    its case-action was last taken); 0: off"""
    max_age: int = 0
    """entries remembered more than this many transitions ago are no longer replayed
    (retired: still compared, still counted for the effects); 0: never"""
    since_change: bool = False
    """a shift's size, its remap and a swap's partner judge only the surprises since the
    change began (``svec``); a swap or a waiting shift names its pair for the average"""


def with_replays(pp: PlanParams, replays: int, recent: int) -> PlanParams:
    """``pp`` with a tick budget of ``replays``, the configured ``recent`` ones capped by it
    (not the current cap, which an earlier low budget cut): the hook of a budget that
    changes between ticks (navbot.learners.replay_budget)."""
    return pp._replace(replay=int(replays), recent=min(int(recent), int(replays)))


#: the memory's counters: filled entries, recent-ring cursor, stored, replays, dropped, clock
MEMORY_META_DTYPE = np.dtype(
    [("nf", np.int64), ("rcur", np.int64), ("stored", np.int64), ("replays", np.int64),
     ("dropped", np.int64), ("clock", np.int64)]
)  # fmt: skip

MEMORY_ARRAYS = (
    "TS", "TS2", "TA", "TR", "TT", "stamp", "cursor", "filled", "fpos", "recent",
    "recent_stamp", "meta", "rng", "spread", "shift", "dsum", "effects", "qsnap", "remap_t",
    "sring", "svec", "slot_t", "CT", "COFF", "CK", "CB", "CW", "AI", "AW", "ahead",
)  # fmt: skip
#: the active-set cache's arrays (not saved: it is exact, so it is simply rebuilt)
CACHE_ARRAYS = ("CT", "COFF", "CK", "CB", "CW", "AI", "AW", "ahead")


@structref.register
class MemoryArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class MemoryArrays(structref.StructRefProxy):
    """The transition memory in one numba struct. Entry ``e = (case * N + j) * memory + t``:
    ``TS``/``TS2`` (M, d) raw s and s', ``TA`` (M, k) normalized action, ``TR`` (M,)
    reward, ``TT`` (M,) terminal flag, ``stamp`` (M,) clock when written (0: empty).
    ``cursor`` (C * N,) ring position per case-action; ``filled`` (M,) the filled
    entries in a dense list (uniform draws), ``fpos`` (M,) each entry's place in it (-1);
    ``recent``/``recent_stamp`` (L,) the trajectory ring; ``meta`` a MEMORY_META_DTYPE
    record; ``rng`` (1,) uint64 splitmix64 state.

    The active-set cache: ``CT`` (M,) the case base's clock when entry e's active sets at
    s and s' were cached (-1: none), ``COFF`` (M,) where they start in the arena (a
    running element count), ``CK`` (M, 2) their sizes, ``CB`` (M, 2) the hash buckets of
    s and s', ``CW`` (M, 2) the squared norms of their weights; the arena ``AI`` (A,)
    int32 case ids and ``AW`` (A,) float64 weights, filled as a ring from ``ahead`` (1,).
    """


structref.define_proxy(MemoryArrays, MemoryArraysType, list(MEMORY_ARRAYS))


# -- kernels --------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _mix_below(x, n):
    """splitmix64's output of state ``x`` as a uniform integer in [0, n)."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return np.int64(x % np.uint64(n))


@njit(cache=True)
def _rand_below(rng, n):
    """splitmix64: a uniform integer in [0, n)."""
    x = rng[0] + np.uint64(0x9E3779B97F4A7C15)
    rng[0] = x
    return _mix_below(x, n)


@njit(cache=True)
def _peek_below(rng, ahead, n):
    """What the ``ahead``-th next ``_rand_below(rng, n)`` will draw (1: the next one),
    without drawing it."""
    return _mix_below(rng[0] + np.uint64(0x9E3779B97F4A7C15) * np.uint64(ahead), n)


@njit(cache=True)
def _remember(ca, mem, pp, owner, j, s, an, r, s2, terminal):
    """Store one real transition under (owner case, grid action j); drop stale entries.
    Returns the entry written."""
    mm = mem.meta[0]
    m = pp.memory
    cj = owner * (ca.Q.shape[1]) + j
    base = cj * m
    d = s.size
    if pp.surprise2 > 0.0 or pp.surprise_reward > 0.0:
        for jj in range(mem.shift.shape[0]):  # the shift statistics forget as they go
            _decay_shift(mem.shift[jj], SHIFT_KEEP)
        if _compare(ca, mem, pp, base, j, s, r, s2, terminal):
            _maybe_shift(ca, mem, pp, j)
            if pp.surprise_case:
                N = ca.Q.shape[1]
                for e in range(owner * N * m, (owner + 1) * N * m):
                    if mem.stamp[e] != 0:
                        _drop(mem, e)
    e = base + mem.cursor[cj] % m
    mem.cursor[cj] += 1
    if mem.fpos[e] < 0:
        mem.filled[mm.nf] = e
        mem.fpos[e] = mm.nf
        mm.nf += 1
    for i in range(d):
        mem.TS[e, i] = s[i]
        mem.TS2[e, i] = s2[i]
    for i in range(mem.TA.shape[1]):
        mem.TA[e, i] = an[i]
    mem.TR[e] = r
    mem.TT[e] = terminal
    mem.CT[e] = -1
    mm.clock += 1
    mem.stamp[e] = mm.clock
    if pp.max_age > 0 and mm.clock % AGE_EVERY == 0:
        _retire_aged(mem, pp.max_age)  # the new entry e is the youngest: it stays
    L = mem.recent.size
    if L > 0:
        q = mm.rcur % L
        mem.recent[q] = e
        mem.recent_stamp[q] = mm.clock
        mm.rcur += 1
    mm.stored += 1
    return e


@njit(cache=True)
def _nearest(ids, d2, k):
    b = 0
    for p in range(1, k):
        if d2[p] < d2[b]:
            b = p
    return ids[b]


class TransitionMemory:
    """The planner's memory of real transitions, sized with a case base's capacity."""

    def __init__(self, case_capacity: int, n_actions: int, dim: int, action_dim: int,
                 memory: int, recent: int, seed: int, cache: int = 0):  # fmt: skip
        self.cache = int(cache)  # arena elements per case (0: no active-set cache)
        self.n_actions = int(n_actions)
        self.dim = int(dim)
        self.action_dim = int(action_dim)
        self.memory = int(memory)
        self.meta = np.zeros(1, dtype=MEMORY_META_DTYPE)
        self.recent = np.zeros(max(0, int(recent)) + 1, dtype=np.int64)
        self.recent_stamp = np.zeros_like(self.recent)
        # [typical squared within-slot mismatch, comparisons behind it, shifts, remaps]
        self.spread = np.zeros(4)
        # the actions' old effects (N, N, d), the clock of each action's value snapshot
        # and (last) of the change they belong to; the snapshot itself is qsnap
        self.effects = np.zeros((self.n_actions, self.n_actions, self.dim))
        # [clock, partner action, change start]: j waits for j' to swap
        self.remap_t = np.full((self.n_actions + 1, 3), -(10**12), dtype=np.int64)
        self.remap_t[:, 1] = -1
        # per grid action: [compared transitions, surprising ones, (unused), sum and sum of
        # squares of the surprising mean mismatches (d each)]; they decay (SHIFT_KEEP)
        self.shift = np.zeros((self.n_actions, 3 + 2 * self.dim))
        self.dsum = np.zeros(self.dim)  # scratch
        # per action: the clocks of its last SURPRISE_RING surprises, then the write count
        self.sring = np.zeros((self.n_actions, SURPRISE_RING + 1), dtype=np.int64)
        # beside each clock, that surprise's mean mismatch (written with since_change only)
        self.svec = np.zeros((self.n_actions, SURPRISE_RING, self.dim))
        ss = np.random.SeedSequence([int(seed), 0x504C414E])  # "PLAN"
        self.rng = ss.generate_state(1, dtype=np.uint64)
        self.case_capacity = 0
        self._alloc(int(case_capacity))

    def _alloc(self, cap: int, keep: int = 0) -> None:
        M = cap * self.n_actions * self.memory
        d, k = self.dim, self.action_dim
        new = {
            "TS": np.zeros((M, d)),
            "TS2": np.zeros((M, d)),
            "TA": np.zeros((M, k)),
            "TR": np.zeros(M),
            "TT": np.zeros(M, dtype=np.bool_),
            "stamp": np.zeros(M, dtype=np.int64),
            "cursor": np.zeros(cap * self.n_actions, dtype=np.int64),
            "slot_t": np.zeros(cap * self.n_actions, dtype=np.int64),
            "filled": np.zeros(M, dtype=np.int64),
            "fpos": np.full(M, -1, dtype=np.int64),
        }
        old = getattr(self, "qsnap", None)
        self.qsnap = np.zeros((cap, self.n_actions))
        if old is not None and keep:
            self.qsnap[:keep] = old[:keep]
        # the cache starts empty at every reallocation (it is exact: values do not change).
        # One 64-byte row per entry holds CT COFF CK CB CW (views into it): a replay reads
        # one cache line of them, not five (the replays wait on memory at 10^4 cases)
        rec = np.zeros((M, 8), dtype=np.int64)
        self.CT, self.COFF, self.CK, self.CB = rec[:, 0], rec[:, 1], rec[:, 2:4], rec[:, 4:6]
        self.CW = rec.view(np.float64)[:, 6:8]
        self.CT[:] = -1
        self.AI = np.zeros(self.cache * cap, dtype=np.int32)
        self.AW = np.zeros(self.cache * cap)
        self.ahead = np.zeros(1, dtype=np.int64)
        if keep:
            ke = keep * self.n_actions * self.memory
            for name, arr in new.items():
                old = getattr(self, name)
                n = keep * self.n_actions if name in ("cursor", "slot_t") else ke
                arr[:n] = old[:n]
        for name, arr in new.items():
            setattr(self, name, arr)
        self.case_capacity = cap
        self.arrays = make_bundle(MemoryArrays, MEMORY_ARRAYS, self)

    def fit(self, case_capacity: int) -> None:
        """Grow with the case base (entries keep their indices)."""
        if case_capacity > self.case_capacity:
            self._alloc(int(case_capacity), keep=self.case_capacity)

    def counters(self) -> dict[str, int]:
        m = self.meta[0]
        return {name: int(m[name]) for name in MEMORY_META_DTYPE.names}

    def nbytes(self) -> int:
        return int(sum(getattr(self, n).nbytes for n in MEMORY_ARRAYS))

    def get_state(self, n_cases: int) -> dict[str, np.ndarray]:
        M = n_cases * self.n_actions * self.memory
        nf = int(self.meta[0]["nf"])
        return {
            "TS": self.TS[:M].copy(),
            "TS2": self.TS2[:M].copy(),
            "TA": self.TA[:M].copy(),
            "TR": self.TR[:M].copy(),
            "TT": self.TT[:M].copy(),
            "stamp": self.stamp[:M].copy(),
            "cursor": self.cursor[: n_cases * self.n_actions].copy(),
            "slot_t": self.slot_t[: n_cases * self.n_actions].copy(),
            "filled": self.filled[:nf].copy(),
            "recent": self.recent.copy(),
            "recent_stamp": self.recent_stamp.copy(),
            "meta": self.meta.view(np.int64).copy(),
            "rng": self.rng.copy(),
            "spread": self.spread.copy(),
            "shift": self.shift.copy(),
            "effects": self.effects.copy(),
            "remap_t": self.remap_t.copy(),
            "qsnap": self.qsnap[:n_cases].copy(),
            "sring": self.sring.copy(),
            "svec": self.svec.copy(),
        }

    def _set_svec(self, state: dict) -> None:
        """The surprises' mean mismatches (absent in saves before since_change: zeros)."""
        self.svec[:] = 0.0
        if "svec" in state:
            svec = np.asarray(state["svec"], dtype=np.float64)
            if svec.shape != self.svec.shape or not np.all(np.isfinite(svec)):
                raise ValueError(
                    f"saved planning memory svec has shape {svec.shape} (expected "
                    f"{self.svec.shape}) or non-finite values"
                )
            self.svec[:] = svec

    def set_state(self, state: dict, n_cases: int, case_capacity: int) -> None:
        M = n_cases * self.n_actions * self.memory
        meta = np.asarray(state["meta"], dtype=np.int64)
        filled = np.asarray(state["filled"], dtype=np.int64)
        shapes = {
            "TS": (M, self.dim), "TS2": (M, self.dim), "TA": (M, self.action_dim),
            "TR": (M,), "TT": (M,), "stamp": (M,), "cursor": (n_cases * self.n_actions,),
            "recent": self.recent.shape, "recent_stamp": self.recent.shape,
        }  # fmt: skip
        for name, shape in shapes.items():
            if np.shape(state[name]) != shape:
                raise ValueError(
                    f"saved planning memory {name} has shape {np.shape(state[name])}, "
                    f"expected {shape}"
                )
        if meta.shape != (6,) or filled.shape != (meta[0],) or np.any(filled >= max(M, 1)):
            raise ValueError("saved planning memory is inconsistent (counters / filled list)")
        if not all(np.all(np.isfinite(state[k])) for k in ("TS", "TS2", "TA", "TR")):
            raise ValueError("saved planning memory holds non-finite transitions")
        # indices the kernels follow without bounds checks
        recent = np.asarray(state["recent"])
        if np.any(filled < 0) or np.any(recent < 0) or np.any(recent >= max(M, 1)):
            raise ValueError("saved planning memory indexes outside its transitions")
        if np.any(meta < 0):
            raise ValueError(f"saved planning memory counters are out of range: {meta}")
        if "spread" in state:
            spread = np.asarray(state["spread"], dtype=np.float64)
            shift = np.asarray(state["shift"], dtype=np.float64)
            if spread.shape != self.spread.shape or shift.shape != self.shift.shape:
                raise ValueError(
                    f"saved planning memory spread/shift have shapes {spread.shape}/"
                    f"{shift.shape}, expected {self.spread.shape}/{self.shift.shape}"
                )
            if not (np.all(np.isfinite(spread)) and np.all(np.isfinite(shift))) or np.any(
                spread < 0
            ):
                raise ValueError("saved planning memory spread/shift must be finite (spread >= 0)")
            effects = np.asarray(state["effects"], dtype=np.float64)
            remap_t = np.asarray(state["remap_t"], dtype=np.int64)
            qsnap = np.asarray(state["qsnap"], dtype=np.float64)
            sring = np.asarray(state["sring"], dtype=np.int64)
            if (
                sring.shape != self.sring.shape
                or np.any(sring < 0)
                or effects.shape != self.effects.shape
                or remap_t.shape != self.remap_t.shape
                or qsnap.shape != (n_cases, self.n_actions)
                or not np.all(np.isfinite(effects))
                or np.any(np.isinf(qsnap))  # NaN: a case stored after the snapshot
            ):
                raise ValueError("saved planning memory effects/remap_t/qsnap are malformed")
        self.case_capacity = 0
        self._alloc(int(case_capacity))
        for name in ("TS", "TS2", "TA", "TR", "TT", "stamp", "cursor"):
            getattr(self, name)[: len(state[name])] = state[name]
        if "slot_t" in state:  # absent in older saves
            slot_t = np.asarray(state["slot_t"], dtype=np.int64)
            if slot_t.shape != (n_cases * self.n_actions,):
                raise ValueError(f"saved planning memory slot_t has shape {slot_t.shape}")
            self.slot_t[: len(slot_t)] = slot_t
        self.filled[: len(filled)] = filled
        self.fpos[filled] = np.arange(len(filled))
        self.recent[:] = state["recent"]
        self.recent_stamp[:] = state["recent_stamp"]
        self.meta[:] = meta.view(MEMORY_META_DTYPE)
        self.rng[:] = np.asarray(state["rng"], dtype=np.uint64)
        self.spread[:] = 0.0
        self.shift[:] = 0.0
        self.effects[:] = 0.0
        self.remap_t[:] = -(10**12)
        self.remap_t[:, 1] = -1
        self.sring[:] = 0
        self._set_svec(state)
        if "spread" in state:  # absent in saves before the relative surprise
            self.spread[:] = spread
            self.shift[:] = shift
            self.effects[:] = effects
            self.remap_t[:] = remap_t
            self.qsnap[:n_cases] = qsnap
            self.sring[:] = sring
        self.arrays = make_bundle(MemoryArrays, MEMORY_ARRAYS, self)


# -- idle-time planning (NavBrain.plan) -------------------------------------------------
def check_budget(max_updates, max_seconds) -> None:
    """Refuse a planning budget that is missing, negative, non-integral or not finite."""
    if max_updates is None and max_seconds is None:
        raise ValueError("plan needs max_updates or max_seconds (or both)")
    if max_updates is not None and (
        isinstance(max_updates, bool) or not isinstance(max_updates, int | np.integer)
        or max_updates < 0
    ):  # fmt: skip
        raise ValueError(f"max_updates must be an integer >= 0, got {max_updates!r}")
    if max_seconds is not None and (
        isinstance(max_seconds, bool) or not isinstance(max_seconds, int | float)
        or not math.isfinite(max_seconds) or max_seconds < 0
    ):  # fmt: skip
        raise ValueError(f"max_seconds must be a finite number >= 0, got {max_seconds!r}")


def spend_budget(replay: Callable[[int], int], max_updates, max_seconds) -> int:
    """Call ``replay(n)`` (n replays, returns those done) until ``max_updates`` are done or
    ``max_seconds`` have passed (in chunks of 16 then); returns the replays done."""
    if max_seconds is None:
        return replay(int(max_updates))
    left = int(max_updates) if max_updates is not None else -1
    deadline = time.perf_counter() + float(max_seconds)
    done = 0
    while left != 0 and time.perf_counter() < deadline:
        chunk = 16 if left < 0 else min(16, left)
        got = replay(chunk)
        if got == 0:
            break
        done += got
        if left > 0:
            left -= got
    return done
