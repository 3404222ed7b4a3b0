"""The planning tick's numba kernels (``navbot.learners.case_based``): the online update,
remember the transition (``navbot.learners.planning``), then replays of remembered
transitions through the same TD update, mostly from the active-set cache.

``_plan_tick`` (one real transition, the tick's replays, the greedy action at s'),
``_replay`` (the replays alone: ``plan()``) and the cache's kernels. They take the
bundles of ``navbot.learners.case_based_kernels`` and the transition memory's
``MemoryArrays`` and ``PlanParams``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from navbot.learners.case_based_kernels import (
    _apply,
    _greedy_at,
    _kept_weights,
    _learn_step,
    _update,
)
from navbot.learners.casebase_kernels import (
    _action_weights,
    _argmax,
    _bucket_of,
    _dist2,
    _query,
    _to_z,
    _weights,
)
from navbot.learners.entry_point import EntryPoint
from navbot.learners.planning import _nearest, _peek_below, _rand_below, _remember
from navbot.learners.planning_change import _stale_reward
from navbot.learners.prefetch import prefetch

__all__: list[str] = []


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


@njit(cache=True, inline="always")
def _prefetch_record(COFF, TR, TT, TAf, na, e):
    """Prefetch hints for entry e's record (no effect on results); ``TAf`` is ``TA``
    flat, ``na`` its row length."""
    prefetch(COFF, e)  # the cache row
    prefetch(TR, e)
    prefetch(TT, e)
    prefetch(TAf, e * na)


@njit(cache=True, inline="always")
def _prefetch_run(CT, COFF, CK, AI, AW, e):
    """Prefetch hints for entry e's cached run in the arena (no effect on results; its
    record should be there by then)."""
    A = AI.size
    if A == 0 or CT[e] < 0:
        return
    o = COFF[e] % A
    end = min(o + CK[e, 0] + CK[e, 1], A)
    for p in range(o, end, 16):  # 64-byte lines
        prefetch(AI, p)
    for p in range(o, end, 8):
        prefetch(AW, p)
    if end > o:
        prefetch(AI, end - 1)
        prefetch(AW, end - 1)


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
    TAf, na = TA.reshape(TA.size), TA.shape[1]
    A = AI.size
    bonus, slot = pp.bonus, pp.memory
    e1 = e2 = 0  # the entries the next draw and the one after will draw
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
            # (the record two draws on, the cached run of the next). Replays leave the
            # filled list as it is: the draw peeked two on is the next draw's next one
            u = t - n_rec
            nf = mm.nf
            if u == 0:
                _prefetch_record(COFF, TR, TT, TAf, na, filled[_peek_below(rng, 1, nf)])
                if n_random > 1:
                    e1 = filled[_peek_below(rng, 2, nf)]
                    _prefetch_record(COFF, TR, TT, TAf, na, e1)
            if u + 2 < n_random:
                e2 = filled[_peek_below(rng, 3, nf)]
                _prefetch_record(COFF, TR, TT, TAf, na, e2)
            if u + 1 < n_random:
                _prefetch_run(CT, COFF, CK, AI, AW, e1)
            e = filled[_rand_below(rng, nf)]
            e1 = e2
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
def _plan_tick_b(pb, s, an, r, s2, terminal, want):
    """``_plan_tick`` on a PlanBundle; returns ``b``, or minus the code (as ``_tick_b``)."""
    _delta, code, b = _plan_tick(pb.ca, pb.cp, pb.ag, pb.ap, pb.lp, pb.mem, pb.pp, s, an, r,
                                 s2, terminal, want)  # fmt: skip
    return b if code == 0 else -code


_plan_tick_b_fast = EntryPoint(_plan_tick_b)
_plan_tick_fast = EntryPoint(_plan_tick)
_replay_fast = EntryPoint(_replay)
