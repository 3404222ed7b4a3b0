"""The case base's numba kernels (``navbot.learners.casebase``): scaling, the hash-grid
query, kernel weights, interpolation, the action kernel, the best action (FRBA) and storing
a case. They take the ``CaseArrays`` struct and ``CaseParams`` of ``casebase``, the
action grid's bundles of ``case_based_kernels``, all by duck typing (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__: list[str] = []


@njit(cache=True)
def _cell_hash(cur, mask):
    h = np.int64(1469598103934665603)
    for t in range(cur.size):
        h = (h ^ cur[t]) * np.int64(1099511628211)
    h ^= h >> np.int64(31)
    return h & mask


@njit(cache=True)
def _to_z(s, low, factor, z):
    """Range-normalize and weight: ``z = (s - low) * factor``; False if s is not finite."""
    ok = True
    for t in range(s.size):
        v = s[t]
        if not np.isfinite(v):
            ok = False
        z[t] = (v - low[t]) * factor[t]
    return ok


@njit(cache=True)
def _bucket_of(z, cell, cur, mask):
    for t in range(z.size):
        cur[t] = np.int64(math.floor(z[t] / cell))
    return _cell_hash(cur, mask)


@njit(cache=True, inline="always")
def _partition(key, ids, d2s, lo, hi, piv):
    """Hoare partition of ids[lo..hi] and d2s[lo..hi] together around ``piv`` of ``key``
    (one of the two): returns (i, j), everything left of i is <= piv, right of j >= piv."""
    i = lo
    j = hi
    while i <= j:
        while key[i] < piv:
            i += 1
        while key[j] > piv:
            j -= 1
        if i <= j:
            ti = ids[i]
            ids[i] = ids[j]
            ids[j] = ti
            td = d2s[i]
            d2s[i] = d2s[j]
            d2s[j] = td
            i += 1
            j -= 1
    return i, j


@njit(cache=True)
def _insertion_by_id(ids, d2s, lo, hi):
    for p in range(lo + 1, hi + 1):
        i = ids[p]
        dd = d2s[p]
        q = p - 1
        while q >= lo and ids[q] > i:
            ids[q + 1] = ids[q]
            d2s[q + 1] = d2s[q]
            q -= 1
        ids[q + 1] = i
        d2s[q + 1] = dd


@njit(cache=True)
def _quick_by_id(ids, d2s, k):
    # in place (ids are distinct, so the order is the unique sorted one); no recursion
    # (numba's cache does not reload recursive kernels safely): an explicit stack, the
    # larger side pushed, so it holds at most log2(k) ranges
    stack = np.empty(128, dtype=np.int64)
    top = 0
    lo = 0
    hi = k - 1
    while True:
        while hi - lo > 16:
            a = ids[lo]
            b = ids[(lo + hi) // 2]
            c = ids[hi]
            piv = max(min(a, b), min(max(a, b), c))  # median of three
            i, j = _partition(ids, ids, d2s, lo, hi, piv)
            if j - lo < hi - i:  # push the larger side, go on with the smaller one
                stack[top] = i
                stack[top + 1] = hi
                hi = j
            else:
                stack[top] = lo
                stack[top + 1] = j
                lo = i
            top += 2
        _insertion_by_id(ids, d2s, lo, hi)
        if top == 0:
            return
        top -= 2
        lo = stack[top]
        hi = stack[top + 1]


@njit(cache=True)
def _rank_by_id(ids, d2s, k, sid, sd2):
    """Sort by id through the scratch ``sid``/``sd2`` (>= k): each id's place is the
    count of smaller ids (they are distinct). k^2 compares, but they vectorize, where the
    insertion sort's shifts wait on one another (a third of a 31-case query's time)."""
    for p in range(k):
        sid[p] = ids[p]
        sd2[p] = d2s[p]
    for p in range(k):
        x = sid[p]
        r = 0
        for q in range(k):
            r += 1 if sid[q] < x else 0
        ids[r] = x
        d2s[r] = sd2[p]


@njit(cache=True)
def _sort_by_id(ids, d2s, k, sid, sd2):
    # by rank up to the scratch's size (64), by the quicksort above
    if k > sid.size:
        _quick_by_id(ids, d2s, k)
    else:
        _rank_by_id(ids, d2s, k, sid, sd2)


@njit(cache=True)
def _keep_nearest(ids, d2s, k, m):
    """Reorder ``ids``/``d2s`` so their first ``m`` (< k) are the m nearest (quickselect on
    d2; deterministic: a fixed pivot rule on a deterministic order)."""
    lo = 0
    hi = k - 1
    while lo < hi:
        piv = d2s[(lo + hi) // 2]
        i, j = _partition(d2s, ids, d2s, lo, hi, piv)
        if m - 1 <= j:
            hi = j
        elif m - 1 >= i:
            lo = i
        else:
            break


@njit(cache=True)
def _query(ca, cp, z, ids, d2s):  # noqa: C901 (numba kernel: one fused scan)
    """Active cases of ``z``: fills ``ids``/``d2s`` (sorted by id), returns their count."""
    Z = ca.Z
    n = ca.meta[0].n
    tau2 = cp.tau2
    cell = cp.cell
    d = z.size
    k = 0
    if cp.brute:
        ca.qwork[0] += n
        for i in range(n):
            dd = 0.0
            for t in range(d):
                diff = Z[i, t] - z[t]
                dd += diff * diff
            if dd < tau2:
                ids[k] = i
                d2s[k] = dd
                k += 1
        if cp.max_active > 0 and k > cp.max_active:
            _keep_nearest(ids, d2s, k, cp.max_active)
            k = cp.max_active
            _sort_by_id(ids, d2s, k, ca.sid, ca.sd2)
        return k
    tau = math.sqrt(tau2)
    ib = ca.ib
    head = ca.head
    nxt = ca.nxt
    bmark = ca.bmark
    stamp = ca.stamp
    own = ib[0]
    lo = ib[1]
    hi = ib[2]
    cur = ib[3]
    for t in range(d):
        own[t] = np.int64(math.floor(z[t] / cell))
        lo[t] = np.int64(math.floor((z[t] - tau) / cell))
        hi[t] = np.int64(math.floor((z[t] + tau) / cell))
        cur[t] = lo[t]
    mask = np.int64(head.size - 1)
    stamp[0] += 1
    st = stamp[0]
    scanned = 0
    while True:
        g = 0.0
        for t in range(d):
            c = cur[t]
            if c < own[t]:
                gap = z[t] - (c + 1) * cell
                g += gap * gap
            elif c > own[t]:
                gap = c * cell - z[t]
                g += gap * gap
        if g < tau2:
            b = _cell_hash(cur, mask)
            if bmark[b] != st:
                bmark[b] = st
                i = head[b]
                while i >= 0:
                    scanned += 1
                    dd = 0.0
                    for t in range(d):
                        diff = Z[i, t] - z[t]
                        dd += diff * diff
                    if dd < tau2:
                        ids[k] = i
                        d2s[k] = dd
                        k += 1
                    i = nxt[i]
        t = 0
        while t < d:
            cur[t] += 1
            if cur[t] <= hi[t]:
                break
            cur[t] = lo[t]
            t += 1
        if t == d:
            break
    ca.qwork[0] += scanned
    if cp.max_active > 0 and k > cp.max_active:
        _keep_nearest(ids, d2s, k, cp.max_active)
        k = cp.max_active
    _sort_by_id(ids, d2s, k, ca.sid, ca.sd2)
    return k


@njit(cache=True)
def _normalized_exp(d2, k, m, inv2, out):
    """``out_p = exp(-(d2_p - m) inv2)`` normalized to sum 1 (``out`` may be ``d2``); returns
    sum out^2. ``m`` is the smallest of ``d2``, so the largest term is exp(0)."""
    tot = 0.0
    for p in range(k):
        out[p] = math.exp(-(d2[p] - m) * inv2)
        tot += out[p]
    ss = 0.0
    for p in range(k):
        out[p] /= tot
        ss += out[p] * out[p]
    return ss


@njit(cache=True)
def _weights(d2s, k, inv2s2, w):
    """Normalized state-kernel weights of the k active cases into ``w``; returns sum w^2."""
    if k == 0:
        return 0.0
    m = d2s[0]
    for p in range(1, k):
        if d2s[p] < m:
            m = d2s[p]
    return _normalized_exp(d2s, k, m, inv2s2, w)


@njit(cache=True, inline="always")
def _dist2(a, b):
    """Squared distance of scaled points, summed as ``_query`` sums it."""
    dd = 0.0
    for t in range(b.size):
        diff = a[t] - b[t]
        dd += diff * diff
    return dd


@njit(cache=True, inline="always")
def _qbar_at(Q, ids, w, off, k, out):
    """``out_j = sum_i w_i q_ij`` over the k active cases ``ids[off:off + k]`` with weights
    ``w[off:off + k]`` (offsets instead of slices: no array view per call)."""
    N = Q.shape[1]
    for j in range(N):
        out[j] = 0.0
    for p in range(off, off + k):
        i = ids[p]
        wp = w[p]
        for j in range(N):
            out[j] += wp * Q[i, j]


@njit(cache=True, inline="always")
def _qbar(Q, ids, w, k, out):
    """``out_j = sum_i w_i q_ij``: the state-interpolated case values."""
    _qbar_at(Q, ids, w, 0, k, out)


@njit(cache=True)
def _action_weights(an, grid, inv2a2, u):
    """Normalized action-kernel weights of the grid at normalized action ``an``; sum u^2."""
    N = grid.shape[0]
    best = 1e300
    for j in range(N):
        dd = 0.0
        for t in range(grid.shape[1]):  # an may be a longer scratch row
            diff = grid[j, t] - an[t]
            dd += diff * diff
        u[j] = dd
        if dd < best:
            best = dd
    return _normalized_exp(u, N, best, inv2a2, u)


@njit(cache=True)
def _q_at(qbar, an, grid, inv2a2, u):
    _action_weights(an, grid, inv2a2, u)
    v = 0.0
    for j in range(qbar.size):
        v += u[j] * qbar[j]
    return v


@njit(cache=True, inline="always")
def _grid_q(qbar, U, out):
    """Q at every grid action: ``out_k = sum_j U[k, j] qbar_j``."""
    N = U.shape[0]
    for a in range(N):
        v = 0.0
        for j in range(N):
            v += U[a, j] * qbar[j]
        out[a] = v


@njit(cache=True, inline="always")
def _argmax(x):
    b = 0
    for j in range(1, x.size):
        if x[j] > x[b]:
            b = j
    return b


@njit(cache=True, inline="always")
def _grid_best(qbar, grid, U, qg, an):
    """The best grid action at interpolated case values ``qbar``: Q over the grid into
    ``qg``, the action into ``an``; returns ``(grid index, value)`` (inlined: a call costs
    about as much as this)."""
    _grid_q(qbar, U, qg)
    b = _argmax(qg)
    for t in range(grid.shape[1]):
        an[t] = grid[b, t]
    return b, qg[b]


@njit(cache=True, inline="always")
def _best_action_at(qbar, grid, U, spacing, ap, qg, u, an, trial):
    """Best action at a state with interpolated case values ``qbar``.

    ``grid``, ``U``, ``spacing`` are the action grid's arrays, ``ap`` its constants
    (``inv2a2``, ``refine``, ``iters``). Grid argmax first (N^2 multiply-adds through U);
    with ``refine`` (continuous actions), ``_refine_best`` around the best grid point.
    Writes the normalized action into ``an``; returns ``(grid index, value)``. Inlined:
    without refine the call and its reads cost about as much as the argmax.
    """
    b, best = _grid_best(qbar, grid, U, qg, an)
    if not ap.refine:
        return b, best
    return b, _refine_best(qbar, grid, spacing, ap, u, an, trial, b, best)


@njit(cache=True)
def _refine_best(qbar, grid, spacing, ap, u, an, trial, b, best):
    """FRBA's refinement of the best grid point ``b`` (value ``best``, normalized action
    in ``an``): coordinate-wise golden-section search on ``Q(s, a) = sum_j u_j(a) qbar_j``
    inside one grid spacing of it (one sweep in 1-D, two above); each evaluation costs N
    kernel terms, so it costs about ``sweeps * k * (iters + 2) * N`` of them (k = action
    dimensions). The refined point replaces ``an`` only if it beats the grid point.
    Returns the value of the action left in ``an``.
    """
    inv2a2 = ap.inv2a2
    iters = ap.iters
    ka = grid.shape[1]
    gr = 0.6180339887498949
    for t in range(ka):
        trial[t] = an[t]
    for _sweep in range(1 if ka == 1 else 2):
        for t in range(ka):
            lo = max(0.0, grid[b, t] - spacing[t])
            hi = min(1.0, grid[b, t] + spacing[t])
            x1 = hi - gr * (hi - lo)
            x2 = lo + gr * (hi - lo)
            trial[t] = x1
            f1 = _q_at(qbar, trial, grid, inv2a2, u)
            trial[t] = x2
            f2 = _q_at(qbar, trial, grid, inv2a2, u)
            for _ in range(iters):
                if f1 >= f2:
                    hi = x2
                    x2 = x1
                    f2 = f1
                    x1 = hi - gr * (hi - lo)
                    trial[t] = x1
                    f1 = _q_at(qbar, trial, grid, inv2a2, u)
                else:
                    lo = x1
                    x1 = x2
                    f1 = f2
                    x2 = lo + gr * (hi - lo)
                    trial[t] = x2
                    f2 = _q_at(qbar, trial, grid, inv2a2, u)
            trial[t] = x1 if f1 >= f2 else x2
    f = _q_at(qbar, trial, grid, inv2a2, u)
    if f > best:
        best = f
        for t in range(ka):
            an[t] = trial[t]
    return best


@njit(cache=True)
def _link(z, i, head, nxt, cell, cur):
    b = _bucket_of(z, cell, cur, np.int64(head.size - 1))
    nxt[i] = head[b]
    head[b] = i


@njit(cache=True)
def _unlink(z, i, head, nxt, cell, cur):
    b = _bucket_of(z, cell, cur, np.int64(head.size - 1))
    p = head[b]
    if p == i:
        head[b] = nxt[i]
    else:
        while p >= 0:
            if nxt[p] == i:
                nxt[p] = nxt[i]
                break
            p = nxt[p]
    nxt[i] = -1


@njit(cache=True)
def _rebuild(ca, cp):
    """Relink every stored case into the (cleared) hash table."""
    head = ca.head
    for b in range(head.size):
        head[b] = -1
    for i in range(ca.meta[0].n):
        _link(ca.Z[i], i, head, ca.nxt, cp.cell, ca.ib[3])


@njit(cache=True)
def _store(ca, cp, s, z, qnew):
    """Store a case at raw state ``s`` (scaled ``z``) with values ``qnew``.

    Returns the slot, or -1 when the base is full and eviction is off. The caller
    guarantees capacity when ``n < max_cases``.
    """
    m = ca.meta[0]
    last = ca.last
    n = m.n
    if cp.max_cases > 0 and n >= cp.max_cases:
        if not cp.lru:
            return -1
        slot = 0
        for i in range(1, n):
            if last[i] < last[slot]:
                slot = i
        if not cp.brute:
            _unlink(ca.Z[slot], slot, ca.head, ca.nxt, cp.cell, ca.ib[3])
        _touch(ca, cp, ca.Z[slot])
        m.evicted += 1
    else:
        slot = n
        m.n = n + 1
    for t in range(z.size):
        ca.Z[slot, t] = z[t]
        ca.S[slot, t] = s[t]
    for j in range(qnew.size):
        ca.Q[slot, j] = qnew[j]
    last[slot] = m.tick
    if not cp.brute:
        _link(z, slot, ca.head, ca.nxt, cp.cell, ca.ib[3])
    _touch(ca, cp, z)
    m.inserted += 1
    return slot


@njit(cache=True)
def _touch(ca, cp, z):
    """A case appeared or left at ``z``: advance the clock and stamp every bucket whose
    cells come within tau_s of ``z`` (the cells a query of any state whose active set
    changed lies in). Brute force: the whole geometry changed."""
    clock = ca.clock
    clock[0] += 1
    if cp.brute:
        clock[1] = clock[0]
        return
    now = clock[0]
    q = now % ca.tclk.size  # the log: the planner's cache checks a stamped bucket exactly
    ca.tclk[q] = now
    for t in range(z.size):
        ca.tz[q, t] = z[t]
    btime = ca.btime
    cell = cp.cell
    tau2 = cp.tau2
    tau = math.sqrt(tau2)
    d = z.size
    own = ca.ib[0]  # the query's scratch: _store's callers query again after it
    lo = ca.ib[1]
    hi = ca.ib[2]
    cur = ca.ib[3]
    for t in range(d):
        own[t] = np.int64(math.floor(z[t] / cell))
        lo[t] = np.int64(math.floor((z[t] - tau) / cell))
        hi[t] = np.int64(math.floor((z[t] + tau) / cell))
        cur[t] = lo[t]
    mask = np.int64(btime.size - 1)
    while True:
        g = 0.0
        for t in range(d):
            c = cur[t]
            if c < own[t]:
                gap = z[t] - (c + 1) * cell
                g += gap * gap
            elif c > own[t]:
                gap = c * cell - z[t]
                g += gap * gap
        if g < tau2:
            btime[_cell_hash(cur, mask)] = now
        t = 0
        while t < d:
            cur[t] += 1
            if cur[t] <= hi[t]:
                break
            cur[t] = lo[t]
            t += 1
        if t == d:
            return
