"""The case base of the paper's model: stored cases, kernels and a spatial index.

A case ``C_i = (s_i, (a_j, q_ij)_{j=1..N})`` holds one value per action of a fixed action
grid ``a_1..a_N``. Distances are range-normalized and weighted: a state ``s`` is mapped to
``z = sqrt(w) * (s - low) / (high - low)`` and ``d^s`` is the Euclidean distance between such
``z``. Actions are range-normalized to ``[0, 1]^k`` the same way (``d^a``).

Kernels are Gaussian, ``K(d) = exp(-d^2 / (2 sigma^2))``. Cases with ``d^s < tau_s`` (the
activation radius) are active; the normalized state weights of the active cases are
``Ks(d_i) / sum_m Ks(d_m)`` and the action weights ``Ka(d_j) / sum_m Ka(d_m)`` (eq. 5, rho=1).
A new case is stored when no case lies within ``Delta_s`` (the density threshold).

Spatial index
    A hash grid over ``z`` with cell side ``L = index_cell * tau_s``. A query visits the
    cells of the box ``z +- tau_s`` whose nearest point is closer than ``tau_s`` (pruned
    enumeration), so its cost depends on the local density of cases, not on their number.
    Cells are hashed into a power-of-two table of bucket heads with one singly linked list
    of cases per bucket (a collision merges two cells' lists; the exact distance test
    filters them). ``L = tau_s`` (the default up to 3-D) visits at most ``3^d`` cells;
    from 4-D on the default is ``L = 2 tau_s``: at most 2 cells per dimension, and a
    second one only when the query lies within ``tau_s`` of the cell's face, so about
    ``(1 + 2 tau_s / L)^d`` cells minus the pruned corners (about 90 at d = 8, against
    6561 for ``3^d``). The price is more candidates per cell; at high dimension that ratio
    is set by how the visited states fill the space (bot perceptions lie near a low-
    dimensional manifold, which keeps it modest). ``index="brute"`` scans every case
    (reference and tests).
    The active set is sorted by case id before any sum, so results do not depend on the
    index layout (a restored case base computes bit-identical values).

Cap and eviction
    ``max_cases = 0`` means unlimited. With a cap, a new case replaces the least recently
    activated one (``eviction="lru"``; ties go to the lowest id; O(n) scan per insertion
    once full) or no case is added (``eviction="none"``; the query simply uses the cases
    present).

The numba kernels (``cache=True``) do the per-transition work in one call each.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import types
from numba.experimental import structref

from navbot.learners.casebase_kernels import _query, _rebuild, _store, _weights
from navbot.spaces import check_array

__all__ = ["CaseArrays", "CaseBase", "CaseParams", "META_DTYPE", "gaussian_weights", "make_bundle"]

EVICTIONS = ("lru", "none")
INDEXES = ("grid", "brute")
#: the changes (cases stored or evicted) the touch log keeps, newest (see ``CaseArrays``)
TOUCH_LOG = 64


def gaussian_weights(d2: np.ndarray, sigma: float) -> np.ndarray:
    """Normalized Gaussian kernel weights for squared distances ``d2`` (reference code)."""
    k = np.exp(-(np.asarray(d2) - np.min(d2)) / (2.0 * sigma * sigma))
    return k / k.sum()


# -- the kernels' argument bundles ----------------------------------------------------
class CaseParams(NamedTuple):
    """The case base's constants as the kernels see them (built by ``CaseBase.params``)."""

    tau2: float
    """tau_s^2: a case is active when its squared distance is below this"""
    delta2: float
    """Delta_s^2: a new case is stored when no case lies closer than this"""
    inv2s2: float
    """1 / (2 sigma_s^2), the state kernel's exponent factor"""
    cell: float
    """hash-grid cell side (normalized, weighted units)"""
    brute: bool
    """scan every case instead of the hash grid"""
    max_cases: int
    """cap on stored cases (0: none)"""
    lru: bool
    """when full, replace the least recently activated case (else refuse)"""
    max_active: int = 0
    """keep at most this many of a query's active cases, the nearest (0: all)"""


#: the case base's counters, one record: cases stored, ticks, updates, insertions, evictions
META_DTYPE = np.dtype(
    [("n", np.int64), ("tick", np.int64), ("updates", np.int64), ("inserted", np.int64),
     ("evicted", np.int64)]
)  # fmt: skip

#: the arrays of ``CaseArrays``, in constructor order
CASE_ARRAYS = (
    "Z", "S", "Q", "last", "nxt", "head", "bmark", "stamp", "meta", "ib", "low", "factor",
    "ids", "d2", "w", "ids2", "d22", "w2", "z", "z2", "btime", "clock", "pids", "pd2", "pz",
    "pmeta", "qwork", "pw", "pww", "tz", "tclk", "sid", "sd2",
)  # fmt: skip


@structref.register
class CaseArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class CaseArrays(structref.StructRefProxy):
    """All arrays of a case base in one numba struct: one kernel argument, not twenty.

    Storage (rows ``0..n-1`` used): ``Z`` (cap, d) scaled centres, ``S`` (cap, d) raw
    centres, ``Q`` (cap, N) values, ``last`` (cap,) tick of last activation, ``nxt`` (cap,)
    bucket list links. Index: ``head``/``bmark`` (hash-table size,) bucket heads and query
    stamps, ``stamp`` (1,). ``meta`` (1,) a ``META_DTYPE`` record of counters. Scaling:
    ``low``/``factor`` (d,), ``z = (s - low) * factor``. Scratch: ``ib`` (4, d) int64,
    ``ids``/``d2``/``w`` and ``ids2``/``d22``/``w2`` (cap,) the active sets at s and s',
    ``z``/``z2`` (d,). Change clock (not saved; what the planner's active-set cache checks):
    ``clock`` (2,) [now, time of the last change of the whole geometry], ``btime``
    (hash-table size,) the time of the last case stored or evicted within tau_s of each
    bucket's cells. The last real transition's active set at s' (the next tick's s):
    ``pids``/``pd2`` (cap,), ``pz`` (d,) its z, ``pmeta`` (2,) [size (-1: none), clock].
    ``qwork`` (1,) the cases queries have scanned so far (a cost counter; not saved).
    ``pw`` (cap,) / ``pww`` (1,) that active set's kernel weights and their squared norm.
    The touch log (not saved): ``tz`` (TOUCH_LOG, d) the z of the case stored or evicted
    at clock c in row ``c % TOUCH_LOG``, ``tclk`` (TOUCH_LOG,) that c (-1: none).
    ``sid``/``sd2`` (64,) the query's sort scratch.
    The struct shares memory with the ``CaseBase`` attributes of the
    same names; ``CaseBase`` rebuilds it whenever it reallocates one of them.
    """


structref.define_proxy(CaseArrays, CaseArraysType, list(CASE_ARRAYS))


def make_bundle(cls, names, source):
    """A struct ``cls`` of ``source``'s arrays ``names``, which also carries them as
    Python attributes (records as ``np.recarray`` views), so the kernels' plain-Python
    twins (navbot.warmup) can run on it too."""
    arrays = [getattr(source, name) for name in names]
    proxy = cls(*arrays)
    for name, arr in zip(names, arrays):
        proxy.__dict__[name] = arr.view(np.recarray) if arr.dtype.names else arr
    return proxy


class CaseBase:
    """Cases over a bounded state box with an ``N``-action grid; see the module docstring.

    ``low``/``high`` bound the states, ``weights`` (d,) multiply the squared normalized
    distances, ``tau_s`` is the activation radius, ``delta_s`` the density threshold and
    ``sigma_s`` the state-kernel width, all in normalized units.
    """

    def __init__(
        self,
        low,
        high,
        n_actions: int,
        tau_s: float,
        delta_s: float,
        sigma_s: float,
        weights=None,
        index: str = "grid",
        index_cell: float = 0.0,
        max_cases: int = 0,
        eviction: str = "lru",
        capacity: int = 1024,
        max_active: int = 0,
    ):
        low = check_array("case base low", low)
        high = check_array("case base high", high, low.shape)
        if low.ndim != 1 or np.any(high <= low):
            raise ValueError(f"case base needs 1-D low < high, got {low} .. {high}")
        d = low.size
        w = np.ones(d) if weights is None else check_array("state weights", weights, (d,))
        if np.any(w <= 0):
            raise ValueError(f"state weights must be > 0, got {w.tolist()}")
        if not isinstance(n_actions, int | np.integer) or n_actions < 1:
            raise ValueError(f"n_actions must be an integer >= 1, got {n_actions!r}")
        if not tau_s > 0:
            raise ValueError(f"tau_s must be > 0, got {tau_s!r}")
        if not 0 < delta_s <= tau_s:
            raise ValueError(f"Delta_s must lie in (0, tau_s={tau_s}], got {delta_s!r}")
        if not sigma_s > 0:
            raise ValueError(f"sigma_s must be > 0, got {sigma_s!r}")
        if index not in INDEXES:
            raise ValueError(f"index must be one of {INDEXES}, got {index!r}")
        if not index_cell >= 0:
            raise ValueError(f"index_cell must be >= 0 (0 = automatic), got {index_cell!r}")
        if not isinstance(max_cases, int) or max_cases < 0:
            raise ValueError(f"max_cases must be an integer >= 0 (0 = no cap), got {max_cases!r}")
        if not isinstance(max_active, int) or max_active < 0:
            raise ValueError(f"max_active must be an integer >= 0 (0 = all), got {max_active!r}")
        if eviction not in EVICTIONS:
            raise ValueError(f"eviction must be one of {EVICTIONS}, got {eviction!r}")
        self.dim = d
        self.n_actions = int(n_actions)
        self.low = low
        self.high = high
        self.state_weights = w
        self.factor = np.sqrt(w) / (high - low)
        self.tau_s = float(tau_s)
        self.delta_s = float(delta_s)
        self.sigma_s = float(sigma_s)
        self.inv2s2 = 1.0 / (2.0 * self.sigma_s**2)
        self.brute = index == "brute"
        self.index = index
        factor = index_cell if index_cell > 0 else (1.0 if d <= 3 else 2.0)
        self.cell = float(factor * tau_s)
        self.max_cases = max_cases
        self.max_active = max_active
        self.lru = eviction == "lru"
        self.eviction = eviction
        cap = max(16, int(capacity))
        if max_cases:
            cap = min(cap, max_cases)
        self.meta = np.zeros(1, dtype=META_DTYPE)
        self.stamp = np.zeros(1, dtype=np.int64)
        self.ib = np.zeros((4, d), dtype=np.int64)
        self.z = np.zeros(d)
        self.z2 = np.zeros(d)
        self.clock = np.zeros(2, dtype=np.int64)  # never reallocated: it only moves on
        self.pz = np.zeros(d)
        self.pmeta = np.array([-1, -1], dtype=np.int64)
        self.qwork = np.zeros(1, dtype=np.int64)
        self.pww = np.zeros(1)
        self.tz = np.zeros((TOUCH_LOG, d))  # never reallocated, as the clock
        self.tclk = np.full(TOUCH_LOG, -1, dtype=np.int64)
        self.sid = np.zeros(64, dtype=np.int64)
        self.sd2 = np.zeros(64)
        self.params = self._params()
        self._alloc(cap)
        self._rehash()

    def _params(self) -> CaseParams:
        return CaseParams(
            tau2=self.tau_s**2,
            delta2=self.delta_s**2,
            inv2s2=self.inv2s2,
            cell=self.cell,
            brute=self.brute,
            max_cases=int(self.max_cases),
            lru=self.lru,
            max_active=int(self.max_active),
        )

    def _bundle(self) -> None:
        """(Re)build ``arrays``, the kernels' view of the current arrays."""
        self.arrays = make_bundle(CaseArrays, CASE_ARRAYS, self)
        self.meta_i = self.meta.view(np.int64)  # meta_i[0] = n, cheaper than the record

    # -- storage ----------------------------------------------------------------------
    def _alloc(self, cap: int) -> None:
        d, N = self.dim, self.n_actions
        self.Z = np.zeros((cap, d))
        self.S = np.zeros((cap, d))
        self.Q = np.zeros((cap, N))
        self.last = np.zeros(cap, dtype=np.int64)
        self.nxt = np.full(cap, -1, dtype=np.int64)
        self.ids = np.zeros(cap, dtype=np.int64)
        self.ids2 = np.zeros(cap, dtype=np.int64)
        self.d2 = np.zeros(cap)
        self.d22 = np.zeros(cap)
        self.w = np.zeros(cap)
        self.w2 = np.zeros(cap)
        self.pids = np.zeros(cap, dtype=np.int64)
        self.pd2 = np.zeros(cap)
        self.pw = np.zeros(cap)

    @property
    def capacity(self) -> int:
        return int(self.Z.shape[0])

    @property
    def n(self) -> int:
        return int(self.meta[0]["n"])

    def counters(self) -> dict[str, int]:
        """The ``META_DTYPE`` counters as ints: n, tick, updates, inserted, evicted."""
        m = self.meta[0]
        return {name: int(m[name]) for name in META_DTYPE.names}

    def _rehash(self) -> None:
        size = 1 << max(4, int(2 * self.capacity - 1).bit_length())
        self.head = np.full(size, -1, dtype=np.int64)
        self.bmark = np.zeros(size, dtype=np.int64)
        self.btime = np.zeros(size, dtype=np.int64)
        self.clock[0] += 1  # every active set may have changed
        self.clock[1] = self.clock[0]
        self.stamp[0] = 0
        self._bundle()
        if not self.brute:
            _rebuild(self.arrays, self.params)

    def set_state_weights(self, weights) -> None:
        """New per-dimension distance weights: rescale every stored case and re-index.

        Only the scaled centres ``Z`` and the index depend on the weights; raw centres
        ``S`` and values ``Q`` are kept.
        """
        w = check_array("state weights", weights, (self.dim,))
        if np.any(w <= 0):
            raise ValueError(f"state weights must be > 0, got {w.tolist()}")
        self.state_weights = w
        self.factor = np.sqrt(w) / (self.high - self.low)
        n = self.n
        self.Z[:n] = self.scale(self.S[:n])
        self._rehash()

    def set_density(self, tau_s: float, delta_s: float, sigma_s: float) -> None:
        """New activation radius, density threshold and kernel width; re-index.

        Stored cases stay where they are; the index cell keeps its size relative to tau_s.
        """
        if not (tau_s > 0 and 0 < delta_s <= tau_s and sigma_s > 0):
            raise ValueError(
                f"case base density needs tau_s > 0, 0 < Delta_s <= tau_s and sigma_s > 0, got "
                f"{tau_s!r}, {delta_s!r}, {sigma_s!r}"
            )
        self.cell = float(self.cell / self.tau_s * tau_s)
        self.tau_s, self.delta_s, self.sigma_s = float(tau_s), float(delta_s), float(sigma_s)
        self.inv2s2 = 1.0 / (2.0 * self.sigma_s**2)
        self.params = self._params()
        self._rehash()

    def reserve(self, extra: int = 1) -> None:
        """Grow the arrays (doubling) so ``extra`` more cases fit, up to ``max_cases``."""
        need = self.n + extra
        if need <= self.capacity:
            return
        if self.max_cases and self.capacity >= self.max_cases:
            return
        cap = self.capacity
        while cap < need:
            cap *= 2
        if self.max_cases:
            cap = min(cap, self.max_cases)
        old = (self.Z, self.S, self.Q, self.last, self.nxt)
        n = self.n
        self._alloc(cap)
        for new, o in zip((self.Z, self.S, self.Q, self.last, self.nxt), old):
            new[:n] = o[:n]
        self._rehash()

    def scale(self, states: np.ndarray) -> np.ndarray:
        """Raw states (n, d) -> normalized, weighted coordinates ``z``."""
        return (np.asarray(states, dtype=np.float64) - self.low) * self.factor

    # -- public helpers (validated; the learner calls the kernels directly) -------------
    def add_cases(self, states, q) -> np.ndarray:
        """Store cases at ``states`` (n, d) with values ``q`` (n, N), without the Delta_s test.

        Bulk insertion for benchmarks and tests; returns the slots used (-1 where a capped
        base without eviction refused the case).
        """
        states = check_array("states", states)
        if states.ndim != 2 or states.shape[1] != self.dim:
            raise ValueError(f"states must have shape (n, {self.dim}), got {states.shape}")
        q = check_array("q", q, (states.shape[0], self.n_actions))
        self.reserve(states.shape[0])
        z = self.scale(states)
        slots = np.empty(states.shape[0], dtype=np.int64)
        for r in range(states.shape[0]):
            if self.n >= self.capacity:
                self.reserve(1)
            slots[r] = _store(self.arrays, self.params, states[r], z[r], q[r])
        return slots

    def neighbours(self, state) -> tuple[np.ndarray, np.ndarray]:
        """Active cases of one state: ``(ids sorted, distances d^s)``."""
        s = check_array("state", state, (self.dim,))
        z = self.scale(s[None])[0]
        k = _query(self.arrays, self.params, z, self.ids, self.d2)
        return self.ids[:k].copy(), np.sqrt(self.d2[:k])

    def activation(self, state) -> tuple[np.ndarray, np.ndarray]:
        """Active cases of one state and their normalized state-kernel weights."""
        ids, d = self.neighbours(state)
        w = np.zeros(len(ids))
        _weights(d**2, len(ids), self.inv2s2, w)
        return ids, w

    def nbytes(self) -> int:
        arrays = (self.Z, self.S, self.Q, self.last, self.nxt, self.head, self.bmark)
        scratch = (self.ids, self.ids2, self.d2, self.d22, self.w, self.w2, self.pids, self.pd2,
                   self.pw)  # fmt: skip
        return int(sum(a.nbytes for a in arrays + scratch))

    def get_state(self) -> dict[str, np.ndarray]:
        n = self.n
        return {
            "centres": self.S[:n].copy(),
            "q": self.Q[:n].copy(),
            "last": self.last[:n].copy(),
            "meta": self.meta.view(np.int64).copy(),
            "weights": self.state_weights.copy(),
            "lengths": np.array([self.tau_s, self.delta_s, self.sigma_s]),
        }

    def set_state(self, state: dict) -> None:
        S = check_array("saved centres", state["centres"])
        n = S.shape[0]
        if S.ndim != 2 or S.shape[1] != self.dim:
            raise ValueError(f"saved centres must have shape (n, {self.dim}), got {S.shape}")
        Q = check_array("saved q", state["q"], (n, self.n_actions))
        last = np.asarray(state["last"], dtype=np.int64)
        meta = np.asarray(state["meta"], dtype=np.int64)
        if last.shape != (n,) or meta.shape != (5,) or meta[0] != n:
            raise ValueError(
                f"saved case base is inconsistent: {n} centres, last {last.shape}, meta {meta}"
            )
        if self.max_cases and n > self.max_cases:
            raise ValueError(f"saved case base has {n} cases, more than max_cases")
        cap = max(16, n)
        if self.max_cases:
            cap = min(max(cap, min(1024, self.max_cases)), self.max_cases)
        # the geometry (learned weights, guarded lengths); absent in older saves
        if "weights" in state:
            w = check_array("saved state weights", state["weights"], (self.dim,))
            if np.any(w <= 0):
                raise ValueError(f"saved state weights must be > 0, got {w.tolist()}")
            self.state_weights = w
            self.factor = np.sqrt(w) / (self.high - self.low)
        if "lengths" in state:
            tau, delta, sigma = check_array("saved lengths", state["lengths"], (3,)).tolist()
            if not (tau > 0 and 0 < delta <= tau and sigma > 0):
                raise ValueError(
                    f"saved lengths (tau_s, Delta_s, sigma_s) invalid: {tau, delta, sigma}"
                )
            self.cell = float(self.cell / self.tau_s * tau)
            self.tau_s, self.delta_s, self.sigma_s = tau, delta, sigma
            self.inv2s2 = 1.0 / (2.0 * sigma**2)
            self.params = self._params()
        self.meta = meta.copy().view(META_DTYPE)
        self._alloc(cap)
        self.S[:n] = S
        self.Z[:n] = self.scale(S)
        self.Q[:n] = Q
        self.last[:n] = last
        self._rehash()
