"""The case-based learner's numba kernels (``navbot.learners.case_based``).

``_learn_step`` (one transition), ``_tick`` (the fused tick: one transition, then the
greedy action at s' from the same query of s', which serves both the bootstrap max and
the next action), ``_plan_tick``/``_replay`` (planning: replays of remembered
transitions, ``navbot.learners.planning``) and ``_greedy_batch``. They take named
bundles: the case base's ``CaseArrays`` struct and ``CaseParams``
(``navbot.learners.casebase``), the action grid's ``ActionArrays`` struct and
``ActionParams``, and the update rule's ``LearnParams``.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import structref

from navbot.learners.casebase import make_bundle
from navbot.learners.casebase_kernels import (
    _action_weights,
    _argmax,
    _best_action,
    _best_action_at,
    _bucket_of,
    _dist2,
    _grid_best,
    _qbar,
    _qbar_at,
    _query,
    _store,
    _to_z,
    _weights,
)
from navbot.learners.entry_point import EntryPoint
from navbot.learners.planning import _nearest, _peek_below, _rand_below, _remember
from navbot.learners.planning_change import _stale_reward
from navbot.learners.prefetch import prefetch
from navbot.spaces import Discrete

__all__ = [
    "ActionArrays",
    "ActionParams",
    "LearnParams",
    "PlanBundle",
    "TickBundle",
    "action_bundle",
    "action_grid",
    "tick_bundle",
]


# -- the kernels' argument bundles ----------------------------------------------------
class ActionParams(NamedTuple):
    """The action grid's constants as the kernels see them."""

    inv2a2: float
    """1 / (2 sigma_a^2), the action kernel's exponent factor"""
    refine: bool
    """refine the best grid action by golden-section search (FRBA; Box actions)"""
    iters: int
    """golden-section steps per coordinate and sweep"""


class LearnParams(NamedTuple):
    """The update rule's constants as the kernels see them."""

    alpha: float
    """step size"""
    gamma: float
    """discount factor"""
    phi: float
    """residual mix: 0 direct, 1 residual gradient"""
    q_default: float
    """Q where no case is active"""
    q_init: float
    """new-case value for init "constant\""""
    alpha_decay: float
    """harmonic step decay (0: none)"""
    init: int
    """index into INITS: 0 paper, 1 interpolate, 2 constant"""
    normalize: int
    """index into NORMALIZE_CODES: 0 none, 1 nlms, 2 nlms-residual"""


@structref.register
class ActionArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ActionArrays(structref.StructRefProxy):
    """The action grid in one numba struct: ``grid`` (N, k) normalized grid actions,
    ``U`` (N, N) action-kernel weights ``U[a, j] = u_j(a_a)``, ``spacing`` (k,) grid
    spacing, ``buf`` (7, max(N, k)) scratch rows: u, u', qbar, Q over the grid, q_new,
    the best normalized action (the tick's greedy action at s' is left here), trial point.
    """


ACTION_ARRAYS = ("grid", "U", "spacing", "buf")
structref.define_proxy(ActionArrays, ActionArraysType, list(ACTION_ARRAYS))


def action_bundle(source) -> ActionArrays:
    """The ``ActionArrays`` struct of ``source``'s arrays ``grid U spacing buf``."""
    return make_bundle(ActionArrays, ACTION_ARRAYS, source)


def action_grid(action_space, action_bins: int, sigma_a: float):
    """``(grid, spacing, U)`` of an action space: the grid actions' normalized kernel
    coordinates (N, k) (a Discrete space's values, else ``action_bins`` points per
    dimension), the grid spacing (k,) (zeros for Discrete) and the action-kernel table
    ``U[a, j] = u_j(a_a)`` (N, N)."""
    if isinstance(action_space, Discrete):
        n = action_space.n
        vals = np.array(action_space.values if action_space.values else range(n), float)
        span = vals.max() - vals.min()
        grid = ((vals - vals.min()) / span if span > 0 else np.zeros(n))[:, None]
        spacing = np.zeros(1)
    else:
        k = action_space.dim
        axes = [np.linspace(0.0, 1.0, action_bins)] * k
        grid = np.array(list(itertools.product(*axes)), dtype=np.float64)
        spacing = np.full(k, 1.0 / (action_bins - 1))
    grid = np.ascontiguousarray(grid)
    N = len(grid)
    inv2a2 = 1.0 / (2.0 * sigma_a**2)
    U = np.zeros((N, N))
    for a in range(N):
        _action_weights(grid[a], grid, inv2a2, U[a])
    return grid, spacing, U


@structref.register
class TickBundleType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class TickBundle(structref.StructRefProxy):
    """The model-free tick's bundles in one struct: ``ca cp ag ap lp`` (the case base's
    arrays and constants, the action grid's, the update rule's). One argument instead of
    five: unboxing costs about 0.1-0.2 us per bundle and the tick is a few microseconds."""


class PlanBundle(structref.StructRefProxy):
    """The planning tick's bundles in one struct: TickBundle's and ``mem pp`` (the
    transition memory's arrays and the planner's constants)."""


@structref.register
class PlanBundleType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


TICK_BUNDLE = ("ca", "cp", "ag", "ap", "lp")
PLAN_BUNDLE = (*TICK_BUNDLE, "mem", "pp")
structref.define_proxy(TickBundle, TickBundleType, list(TICK_BUNDLE))
structref.define_proxy(PlanBundle, PlanBundleType, list(PLAN_BUNDLE))


def tick_bundle(ca, cp, ag, ap, lp, mem=None, pp=None):
    """The TickBundle (``mem`` None) or PlanBundle of these bundles."""
    if mem is None:
        return TickBundle(ca, cp, ag, ap, lp)
    return PlanBundle(ca, cp, ag, ap, lp, mem, pp)


NORMALIZE_CODES = ("none", "nlms", "nlms-residual")
_BEST = 5  # the buf row holding the best normalized action


# -- the per-transition kernels -------------------------------------------------------
@njit(cache=True)
def _previous(ca, ids, d2):
    """The active set at ``ca.z`` from the last transition's s' when ``z`` is that s' and
    no case was stored, evicted or moved since (the change clock): fills ``ids``/``d2``
    as ``_query`` would and returns its size, else -1."""
    pm = ca.pmeta
    k = pm[0]
    if k < 0 or pm[1] != ca.clock[0]:
        return -1
    for t in range(ca.z.size):
        if ca.z[t] != ca.pz[t]:
            return -1
    for p in range(k):
        ids[p] = ca.pids[p]
        d2[p] = ca.pd2[p]
    return k


@njit(cache=True)
def _keep_next(ca, k2, ww2):
    """Keep the active set at s' (``ca.ids2``/``ca.d22``, its weights ``ca.w2`` and their
    squared norm ``ww2``, ``ca.z2``) for ``_previous``."""
    pm = ca.pmeta
    pm[0] = k2
    pm[1] = ca.clock[0]
    for t in range(ca.z2.size):
        ca.pz[t] = ca.z2[t]
    for p in range(k2):
        ca.pids[p] = ca.ids2[p]
        ca.pd2[p] = ca.d22[p]
        ca.pw[p] = ca.w2[p]
    ca.pww[0] = ww2


@njit(cache=True)
def _kept_weights(ca, k, w):
    """The kept set's weights into ``w`` (what ``_weights`` of its ``pd2`` gives: the
    clock guarantees the geometry, so inv2s2, is the same); returns their squared norm."""
    for p in range(k):
        w[p] = ca.pw[p]
    return ca.pww[0]


@njit(cache=True)
def _new_case(ca, cp, ag, lp, s, r, k):
    """Store a case at s (its values by ``lp.init``; u = ``ag.buf[0]``); returns the new
    size of the active set at s (``ca.ids``/``ca.d2``, re-queried)."""
    Q = ca.Q
    N = Q.shape[1]
    u = ag.buf[0]
    qnew = ag.buf[4]
    if lp.init == 1 and k > 0:
        _weights(ca.d2, k, cp.inv2s2, ca.w)
        _qbar(Q, ca.ids, ca.w, k, qnew)
    elif lp.init == 2:
        for j in range(N):
            qnew[j] = lp.q_init
    else:
        for j in range(N):
            qnew[j] = r * u[j]
    if _store(ca, cp, s, ca.z, qnew) >= 0:
        k = _query(ca, cp, ca.z, ca.ids, ca.d2)
    return k


@njit(cache=True)
def _learn_step(ca, cp, ag, ap, lp, s, an, r, s2, terminal, replay):
    """One learning step; returns ``(delta, code, k, k2)``, code 1/2 = s/s' not finite.

    On return ``ca.ids[:k]``/``ca.d2[:k]`` hold the active set at s and
    ``ca.ids2[:k2]``/``ca.w2[:k2]`` the one at s' (unless terminal). ``replay``: a
    remembered transition (planning): no new case, no tick, no LRU refresh.
    """
    if not _to_z(s, ca.low, ca.factor, ca.z):
        return 0.0, 1, 0, 0
    if not terminal and not _to_z(s2, ca.low, ca.factor, ca.z2):
        return 0.0, 2, 0, 0
    ids = ca.ids
    w = ca.w
    m = ca.meta[0]
    uu = _action_weights(an, ag.grid, ap.inv2a2, ag.buf[0])
    k = -1
    if not replay:
        m.tick += 1
        k = _previous(ca, ids, ca.d2)
    kept = k >= 0
    if k < 0:
        k = _query(ca, cp, ca.z, ids, ca.d2)
    dmin = 1e300
    for p in range(k):
        if ca.d2[p] < dmin:
            dmin = ca.d2[p]
    if not replay and (k == 0 or dmin >= cp.delta2):
        k = _new_case(ca, cp, ag, lp, s, r, k)
        kept = False
    if kept:
        ww = _kept_weights(ca, k, w)
    else:
        ww = _weights(ca.d2, k, cp.inv2s2, w)
    k2 = 0
    ww2 = 0.0
    if not terminal:
        k2 = _query(ca, cp, ca.z2, ca.ids2, ca.d22)
        if k2 > 0:
            ww2 = _weights(ca.d22, k2, cp.inv2s2, ca.w2)
        if not replay:  # the next tick's s is most likely this s'
            _keep_next(ca, k2, ww2)
    delta = _apply(ca, ag, ap, lp, ids, w, k, ww, ca.ids2, ca.w2, k2, ww2, uu, r, terminal,
                   replay)  # fmt: skip
    return delta, 0, k, k2


@njit(cache=True, inline="always")
def _apply(ca, ag, ap, lp, ids, w, k, ww, ids2, w2, k2, ww2, uu, r, terminal, replay):
    """The TD update of one transition given its active sets (weights ``w``/``w2``, their
    squared norms ``ww``/``ww2``) and the action weights ``u = ag.buf[0]`` (squared norm
    ``uu``); returns delta. ``_update`` on the bundles' arrays."""
    return _update(ca.Q, ca.last, ca.meta[0], ag.grid, ag.U, ag.spacing, ag.buf, ap, lp,
                   ids, w, 0, k, ww, ids2, w2, 0, k2, ww2, uu, r, terminal, replay)  # fmt: skip


@njit(cache=True)
def _update(Q, last, m, grid, U, spacing, buf, ap, lp, I, W, off, k, ww, I2, W2, off2, k2,  # noqa: C901 numba kernel
            ww2, uu, r, terminal, replay):  # fmt: skip
    """``_apply`` on plain arrays, the active sets at ``I[off:off + k]`` (weights ``W``)
    and ``I2[off2:off2 + k2]`` (``W2``): the replay loop calls it with the cache's arena
    and no struct field read (each costs a reference count pair)."""
    N = Q.shape[1]
    u = buf[0]
    u2 = buf[1]
    qb = buf[2]
    qg = buf[3]
    an2 = buf[_BEST]
    trial = buf[6]
    _qbar_at(Q, I, W, off, k, qb)
    qsa = lp.q_default
    if k > 0:
        qsa = 0.0
        for j in range(N):
            qsa += u[j] * qb[j]
    boot = 0.0
    uu2 = 0.0
    c = lp.phi * lp.gamma
    if k2 == 0:
        c = 0.0
    if not terminal:
        if k2 > 0:
            _qbar_at(Q, I2, W2, off2, k2, qb)
            if ap.refine:
                _b, boot = _best_action_at(qb, grid, U, spacing, ap, qg, u2, an2, trial)
            else:
                _b, boot = _grid_best(qb, grid, U, qg, an2)
            if c != 0.0 or lp.normalize == 2:  # only the residual terms use u'
                uu2 = _action_weights(an2, grid, ap.inv2a2, u2)
        else:
            boot = lp.q_default
    gamma = lp.gamma
    delta = r + gamma * boot - qsa
    norm = 1.0
    gg = ww * uu
    if lp.normalize == 1:
        norm = gg
    elif lp.normalize == 2:
        # |g - c g'|^2 with g.g' = (sum over common cases w_i w'_i) (u . u')
        common = 0.0
        p = off
        q = off2
        while p < off + k and q < off2 + k2:
            if I[p] == I2[q]:
                common += W[p] * W2[q]
                p += 1
                q += 1
            elif I[p] < I2[q]:
                p += 1
            else:
                q += 1
        udot = 0.0
        for j in range(N):
            udot += u[j] * u2[j]
        norm = gg + c * c * ww2 * uu2 - 2.0 * c * common * udot
        if norm < 1e-3 * gg:
            norm = 1e-3 * gg
    if k > 0 and norm > 0.0:
        step = lp.alpha * delta / norm
        if lp.alpha_decay > 0.0:
            step /= 1.0 + m.updates / lp.alpha_decay
        for p in range(off, off + k):
            i = I[p]
            a = step * W[p]
            for j in range(N):
                Q[i, j] += a * u[j]
            if not replay:
                last[i] = m.tick
        if c != 0.0:
            step2 = step * c
            for p in range(off2, off2 + k2):
                i = I2[p]
                a = step2 * W2[p]
                for j in range(N):
                    Q[i, j] -= a * u2[j]
    if not replay:
        m.updates += 1  # real transitions only (replays are counted by the memory)
    return delta


@njit(cache=True)
def _tick(ca, cp, ag, ap, lp, s, an, r, s2):
    """The fused tick: learn the non-terminal ``(s, a, r, s')``, then the greedy action at
    ``s'`` from the same query (the active set at s' does not change during the update,
    only its values): returns ``(delta, code, grid index)``, the normalized greedy action
    in ``ag.buf[_BEST]``. Bit-identical to ``_learn_step`` followed by a greedy query.
    """
    delta, code, _k, k2 = _learn_step(ca, cp, ag, ap, lp, s, an, r, s2, False, False)
    if code != 0:
        return delta, code, 0
    return delta, 0, _greedy_at(ca.Q, ca.ids2, ca.w2, k2, ag, ap, lp)


@njit(cache=True)
def _greedy_at(Q, ids, w, k, ag, ap, lp):
    """The greedy grid index from the k active cases ``ids`` with weights ``w`` (Q's
    default when none is active); leaves its action and the grid's Q in the buffers."""
    buf = ag.buf
    qb = buf[2]
    if k > 0:
        _qbar(Q, ids, w, k, qb)
    else:
        for j in range(qb.size):
            qb[j] = lp.q_default
    b, _v = _best_action(qb, ag, ap, buf[3], buf[1], buf[_BEST], buf[6])
    return b


@njit(cache=True)
def _replay_miss(ca, cp, ag, ap, lp, mem, e, r):
    """Replay remembered transition ``e`` with reward ``r`` (the online update without a
    new case) without a valid cache entry: query both active sets, cache them (when the
    arena has room) and update. Returns the case rows the update read (the sizes of both
    active sets)."""
    terminal = mem.TT[e]
    A = mem.AI.size
    if A == 0:
        _d, _c, k, k2 = _learn_step(ca, cp, ag, ap, lp, mem.TS[e], mem.TA[e], r, mem.TS2[e],
                                    terminal, True)  # fmt: skip
        return k + k2
    uu = _action_weights(mem.TA[e], ag.grid, ap.inv2a2, ag.buf[0])
    if not _to_z(mem.TS[e], ca.low, ca.factor, ca.z):
        return 0
    k = _query(ca, cp, ca.z, ca.ids, ca.d2)
    ww = _weights(ca.d2, k, cp.inv2s2, ca.w)
    k2 = 0
    ww2 = 0.0
    if not terminal:
        _to_z(mem.TS2[e], ca.low, ca.factor, ca.z2)
        k2 = _query(ca, cp, ca.z2, ca.ids2, ca.d22)
        if k2 > 0:
            ww2 = _weights(ca.d22, k2, cp.inv2s2, ca.w2)
    _cache(ca, cp, mem, e, k, ww, k2, ww2, terminal)
    _apply(ca, ag, ap, lp, ca.ids, ca.w, k, ww, ca.ids2, ca.w2, k2, ww2, uu, r, terminal,
           True)  # fmt: skip
    return k + k2


@njit(cache=True)
def _cache(ca, cp, mem, e, k, ww, k2, ww2, terminal):
    """Cache entry e's active sets, ``ca.ids``/``ca.w`` at ``ca.z`` (s) and
    ``ca.ids2``/``ca.w2`` at ``ca.z2`` (s', unless terminal), with their weights' squared
    norms, when the arena has room."""
    A = mem.AI.size
    n = k + k2
    if A == 0 or n > A:
        return
    mask = np.int64(ca.btime.size - 1)
    if not terminal:
        mem.CB[e, 1] = _bucket_of(ca.z2, cp.cell, ca.ib[3], mask)
    head = mem.ahead[0]
    pos = head % A
    if pos + n > A:  # keep each entry's run contiguous: skip the arena's tail
        head += A - pos
        pos = 0
    for p in range(k):
        mem.AI[pos + p] = ca.ids[p]
        mem.AW[pos + p] = ca.w[p]
    for p in range(k2):
        mem.AI[pos + k + p] = ca.ids2[p]
        mem.AW[pos + k + p] = ca.w2[p]
    mem.COFF[e] = head
    mem.ahead[0] = head + n
    mem.CT[e] = ca.clock[0]
    mem.CK[e, 0] = k
    mem.CK[e, 1] = k2
    mem.CB[e, 0] = _bucket_of(ca.z, cp.cell, ca.ib[3], mask)
    mem.CW[e, 0] = ww
    mem.CW[e, 1] = ww2


@njit(cache=True)
def _untouched(ca, cp, mem, e, ct, terminal):
    """True when every case stored or evicted since clock ``ct`` (all in the touch log)
    lies at tau_s or farther from entry e's s and s': its active sets cached at ``ct`` are
    still the ones a query gives. Uses ``ca.z``/``ca.z2`` as scratch."""
    now = ca.clock[0]
    tclk = ca.tclk
    L = tclk.size
    if now - ct > L:
        return False
    _to_z(mem.TS[e], ca.low, ca.factor, ca.z)
    if not terminal:
        _to_z(mem.TS2[e], ca.low, ca.factor, ca.z2)
    for c in range(ct + 1, now + 1):
        q = c % L
        if tclk[q] != c:
            return False
        if _dist2(ca.tz[q], ca.z) < cp.tau2:
            return False
        if not terminal and _dist2(ca.tz[q], ca.z2) < cp.tau2:
            return False
    return True


@njit(cache=True)
def _sum_sq(w, k):
    """sum w_p^2 in order: what ``_weights`` returned for these weights, bit for bit."""
    ss = 0.0
    for p in range(k):
        ss += w[p] * w[p]
    return ss


@njit(cache=True)
def _prefetch_draw(mem, ahead, nf, arena):
    """Prefetch hints for the uniform draw ``ahead`` places on (no effect on results):
    its entry's record, or (``arena``; the record is there by then) its cached run."""
    e = mem.filled[_peek_below(mem.rng, ahead, nf)]
    if not arena:
        prefetch(mem.COFF, e)  # the cache row
        prefetch(mem.TR, e)
        prefetch(mem.TT, e)
        prefetch(mem.TA.reshape(mem.TA.size), e * mem.TA.shape[1])
        return
    A = mem.AI.size
    if A == 0 or mem.CT[e] < 0:
        return
    o = mem.COFF[e] % A
    end = min(o + mem.CK[e, 0] + mem.CK[e, 1], A)
    for p in range(o, end, 16):  # 64-byte lines
        prefetch(mem.AI, p)
    for p in range(o, end, 8):
        prefetch(mem.AW, p)
    if end > o:
        prefetch(mem.AI, end - 1)
        prefetch(mem.AW, end - 1)


@njit(cache=True)
def _replay(ca, cp, ag, ap, lp, mem, pp, n_recent, n_random, work):
    """Replay remembered transitions: the trajectory's previous ``n_recent`` newest first
    (the current one, just learned online, is skipped), then ``n_random`` uniform draws,
    stopping early once ``work`` case rows have been read (the active sets' sizes plus the
    cases the queries of cache misses scanned; 0: no bound). Returns the updates done."""
    mm = mem.meta[0]
    done = 0
    L = mem.recent.size
    n_rec = max(0, min(n_recent + 1, mm.rcur, L) - 1)  # recent entries 1 .. n_rec back
    qwork = ca.qwork
    q0 = qwork[0]
    rows = 0
    # the arrays a cache hit reads, out of the bundles once: every struct field read costs
    # a reference count pair, about a tenth of a cached replay
    Q, last, m = ca.Q, ca.last, ca.meta[0]
    grid, U, spacing, buf = ag.grid, ag.U, ag.spacing, ag.buf
    TT, TA, TR, CT, COFF = mem.TT, mem.TA, mem.TR, mem.CT, mem.COFF
    CK, CB, CW, AI, AW, ahead = mem.CK, mem.CB, mem.CW, mem.AI, mem.AW, mem.ahead
    clock, btime = ca.clock, ca.btime
    recent, recent_stamp, stamp, filled, rng = (mem.recent, mem.recent_stamp, mem.stamp,
                                                mem.filled, mem.rng)  # fmt: skip
    A = AI.size
    bonus, slot = pp.bonus, pp.memory
    exact = pp.work == 0  # a work bound counts a miss's queries: hits stay as they were
    for t in range(n_rec + n_random):
        if t < n_rec:  # the trajectory's previous transitions, newest first
            if work > 0 and rows + qwork[0] - q0 >= work:
                break
            q = (mm.rcur - 2 - t) % L
            e = recent[q]
            if stamp[e] != recent_stamp[q]:
                continue  # overwritten or dropped since
        else:  # uniform draws
            if mm.nf == 0 or (work > 0 and rows + qwork[0] - q0 >= work):
                break
            # the draws wait on memory one after another: start the next ones' loads
            # (the record two draws on, the cached run of the next)
            u = t - n_rec
            if u == 0:
                _prefetch_draw(mem, 1, mm.nf, False)
                if n_random > 1:
                    _prefetch_draw(mem, 2, mm.nf, False)
            if u + 2 < n_random:
                _prefetch_draw(mem, 3, mm.nf, False)
            if u + 1 < n_random:
                _prefetch_draw(mem, 2, mm.nf, True)
            e = filled[_rand_below(rng, mm.nf)]
        # replay e with its active sets at s and s' from the cache while no case was
        # stored or evicted within tau_s of either since they were cached (the case base's
        # change clock): the cached ids and weights are the ones a query would give, so
        # the result is the same bit for bit
        terminal = TT[e]
        r = TR[e] if bonus == 0.0 else _stale_reward(mem, e, slot, bonus)
        ct = CT[e]
        off = COFF[e]
        hit = A > 0 and ct >= clock[1] and ahead[0] - off <= A
        if hit and (btime[CB[e, 0]] > ct or (not terminal and btime[CB[e, 1]] > ct)):
            # a case came or went in a bucket's cells near s or s' since; the touch log
            # tells whether within tau_s of them (the cells reach farther, and collide)
            hit = exact and _untouched(ca, cp, mem, e, ct, terminal)
            if hit:
                CT[e] = clock[0]
        if hit:
            uu = _action_weights(TA[e], grid, ap.inv2a2, buf[0])
            k = CK[e, 0]
            k2 = CK[e, 1]
            pos = off % A
            _update(Q, last, m, grid, U, spacing, buf, ap, lp, AI, AW, pos, k, CW[e, 0], AI,
                    AW, pos + k, k2, CW[e, 1], uu, r, terminal, True)  # fmt: skip
            rows += k + k2
        else:
            rows += _replay_miss(ca, cp, ag, ap, lp, mem, e, r)
        done += 1
    mm.replays += done
    return done


@njit(cache=True)
def _plan_tick(ca, cp, ag, ap, lp, mem, pp, s, an, r, s2, terminal, want):
    """The planning tick: the online update, remember the transition, spend the tick's
    replay budget, then (``want``) the greedy action at s'. Returns ``(delta, code, b)``."""
    delta, code, k, k2 = _learn_step(ca, cp, ag, ap, lp, s, an, r, s2, terminal, False)
    if code != 0:
        return delta, code, 0
    if k > 0:
        owner = _nearest(ca.ids, ca.d2, k)
        j = _argmax(ag.buf[0])  # the grid action nearest to a (u is largest there)
        e = _remember(ca, mem, pp, owner, j, s, an, r, s2, terminal)
        if pp.work == 0:
            # the online update's active sets are the ones the entry's first replay would
            # query: cached now, that replay is no miss (about 1 in 3 misses). Not with a
            # work bound, which counts a miss's queries
            _cache(ca, cp, mem, e, k, _sum_sq(ca.w, k), k2, _sum_sq(ca.w2, k2), terminal)
    _replay(ca, cp, ag, ap, lp, mem, pp, pp.recent, pp.replay - pp.recent, pp.work)
    b = 0
    if want:  # the greedy action at s', whose active set the online update left in pids
        k2 = ca.pmeta[0]
        _kept_weights(ca, k2, ca.w2)
        b = _greedy_at(ca.Q, ca.pids, ca.w2, k2, ag, ap, lp)
    return delta, 0, b


@njit(cache=True)
def _greedy_batch(ca, cp, ag, ap, lp, states, out_idx, out_an, out_q):
    """Greedy grid index, normalized action and Q over the grid for each state.

    Returns the index of the first non-finite state, or -1.
    """
    buf = ag.buf
    qg = buf[3]
    an = buf[_BEST]
    z = ca.z
    N = ca.Q.shape[1]
    for r in range(states.shape[0]):
        if not _to_z(states[r], ca.low, ca.factor, z):
            return r
        k = _query(ca, cp, z, ca.ids, ca.d2)
        _weights(ca.d2, k, cp.inv2s2, ca.w)  # k == 0: returns at once
        out_idx[r] = _greedy_at(ca.Q, ca.ids, ca.w, k, ag, ap, lp)
        for t in range(ag.grid.shape[1]):
            out_an[r, t] = an[t]
        for j in range(N):
            out_q[r, j] = qg[j]
    return -1


@njit(cache=True)
def _tick_b(tb, s, an, r, s2):
    """``_tick`` on a TickBundle."""
    return _tick(tb.ca, tb.cp, tb.ag, tb.ap, tb.lp, s, an, r, s2)


@njit(cache=True)
def _plan_tick_b(pb, s, an, r, s2, terminal, want):
    """``_plan_tick`` on a PlanBundle."""
    return _plan_tick(pb.ca, pb.cp, pb.ag, pb.ap, pb.lp, pb.mem, pb.pp, s, an, r, s2, terminal,
                      want)  # fmt: skip


_learn_fast = EntryPoint(_learn_step)
_tick_b_fast = EntryPoint(_tick_b)
_plan_tick_b_fast = EntryPoint(_plan_tick_b)
_tick_fast = EntryPoint(_tick)
_plan_tick_fast = EntryPoint(_plan_tick)
_replay_fast = EntryPoint(_replay)
_greedy_fast = EntryPoint(_greedy_batch)
