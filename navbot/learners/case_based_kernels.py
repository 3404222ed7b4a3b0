"""The case-based learner's numba kernels (``navbot.learners.case_based``).

``_learn_step`` (one transition), ``_tick`` (the fused tick: one transition, then the
greedy action at s' from the same query of s', which serves both the bootstrap max and
the next action) and ``_greedy_batch``; the planning tick and its replays are
``navbot.learners.replay_kernels``. They take named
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
    _best_action_at,
    _qbar,
    _qbar_at,
    _query,
    _store,
    _to_z,
    _weights,
)
from navbot.learners.entry_point import EntryPoint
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
            _b, boot = _best_action_at(qb, grid, U, spacing, ap, qg, u2, an2, trial)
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
    default when none is active); leaves its action and the grid's Q in the buffers.
    Its helpers are inlined: the calls and their struct reads were half of this."""
    buf = ag.buf
    qb = buf[2]
    if k > 0:
        _qbar(Q, ids, w, k, qb)
    else:
        for j in range(qb.size):
            qb[j] = lp.q_default
    b, _v = _best_action_at(qb, ag.grid, ag.U, ag.spacing, ap, buf[3], buf[1], buf[_BEST],
                            buf[6])  # fmt: skip
    return b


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
    """``_tick`` on a TickBundle; returns the grid index, or minus the code (one int: a
    tuple's boxing was a tenth of the call)."""
    _delta, code, b = _tick(tb.ca, tb.cp, tb.ag, tb.ap, tb.lp, s, an, r, s2)
    return b if code == 0 else -code


_learn_fast = EntryPoint(_learn_step)
_tick_b_fast = EntryPoint(_tick_b)
_tick_fast = EntryPoint(_tick)
_greedy_fast = EntryPoint(_greedy_batch)
