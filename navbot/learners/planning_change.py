"""Change tracking for the planner's memory (``navbot.learners.planning``).

Surprise: a new transition is compared with the ones its case-action slot remembers. The
displacement mismatch ``|(z(s') - z(s)) - (z(s'_e) - z(s_e))|`` (normalized units) is
judged against ``surprise`` times the world's typical mismatch within a slot, a running
RMS of the mismatches that were not surprising (``spread[0]``): the threshold carries no
world's units. Stale entries (and, with ``surprise_scope = "case"``, every entry of the
case) are dropped, so the case re-learns from its first visit after a change.

Shift: when one action's surprises are at least ``SHIFT_SHARE`` of its compared
transitions, number ``shift_min`` (decaying counts) and agree on one displacement (their
spread is small against their mean), the world changed the same way everywhere (a
reversed or weaker engine): that action's entries older than the change (the oldest
surprise of the newest dense run) are shifted by the mean mismatch, so the memory of
regions not yet revisited describes the new world at once.

Remap: if the shift of action j equals what another action j' used to do differently
(``effects``, measured from the memory before the change), j now does what j' did. When
j''s own surprises, too few yet for a shift of their own, already point the other way
(``SWAP_EVIDENCE``, ``SWAP_AGREE``), or when j' then shifts the other way, the two
swapped (inverted controls): they swap their values (those they had when the first of
them shifted, if j' shifts later). Waiting for j''s shift cost up to 30 episodes after an
engine reversal: once j's values moved, the policy may stop taking j' at all.

Stale actions (``replay_bonus``, Dyna-Q+): a slow change shows no surprise where the policy
no longer goes, and a stronger engine makes actions better that the policy stopped taking
(a shortcut opens). A replayed transition's reward gains ``bonus * sqrt(tau)``, ``tau`` the
transitions remembered since its case-action was last taken, so the optimism flows back
through the replays until the action is taken again and re-measured.

Age (``memory_age``): entries remembered more than ``max_age`` transitions ago retire
(every ``AGE_EVERY`` remembered transitions): they are no longer replayed. A slot the
policy keeps visiting renews its entries long before that; what retires are the actions it
stopped taking. Under a slow drift their old transitions show no surprise (nothing new is
compared with them), yet they describe an engine that is gone, and their replays also move
the taken action's values at the neighbouring cases (a replay updates every active case)
towards that old engine. A retired entry is still compared with new transitions and still
counts for the actions' effects: dropped outright, a reversal found no effects to remap by
(80 steps at 100 episodes after the first flip, seed 0, against 52 before it).

Since the change (``since_change``): the shift statistics decay over about 500 remembered
transitions, so a few surprises from before the change (a wall's velocity reset: three
times an engine reversal's mismatch) bend their mean. Then the partner of a reversal does
not agree, the swap waits for its own shift, and may never come (seed 0's second flip
with memory_age: 420 steps for 90 episodes). With ``since_change`` each surprise's mean
mismatch is kept in a ring beside its clock (``svec``). Whether an action shifts is decided
as without it (under a drift, a decision on the median fired shifts where none fired
before), except for the partner a shift waits for (its own statistics are the polluted
ones). The shift itself, its remap and the partner's agreement take the median of the
surprises since the change began (the newest dense run; it can still hold a few
unrelated ones). A swap at the
first shift then also swaps the greedy policy's averaged values (``value_average``) in
place of restarting them: the swapped average is the policy from before the change,
relabelled (``remap_t[N, 1:]`` name the pair and the change count). A shift that waits
for its partner has the average keep a snapshot, and the later swap takes it, relabelled
(as the values take ``qsnap``); cases stored while it waits swap their own values.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__: list[str] = []

WARM = 100.0  # comparisons before the typical within-slot mismatch is trusted
SURPRISE_RING = 64  # the last surprises of an action, whose dense run dates a change
SURPRISE_GAP = 64  # remembered transitions between two surprises of one dense run
TINY = 1e-12  # squared mismatch (normalized) below which nothing is a surprise: rounding
SPREAD_WINDOW = 1000.0  # comparisons the running mean of that mismatch spans
SHIFT_KEEP = 1.0 - 1.0 / 500.0  # per remembered transition: the shift statistics' memory
SHIFT_SHARE = 0.25  # of the compared transitions of an action that must be surprises
REMAP_WINDOW = 20000  # remembered transitions within which shifts belong to one change
SWAP_EVIDENCE = 8.0  # surprises of j' (decaying count) that may confirm a swap with j
SWAP_AGREE = 0.25  # their mean mismatch lies within sqrt(this) x j''s mirrored effect
AGE_EVERY = 1024  # remembered transitions between two sweeps for aged entries (memory_age)


@njit(cache=True)
def _drop(mem, e):
    """Empty entry ``e`` (swap-remove from the filled list; a retired entry is in none)."""
    if mem.stamp[e] == 0:
        return
    _unlist(mem, e)
    mem.stamp[e] = 0
    mem.meta[0].dropped += 1


@njit(cache=True)
def _unlist(mem, e):
    """Take entry ``e`` out of the filled list (the replays' draws); its data stay."""
    mm = mem.meta[0]
    p = mem.fpos[e]
    if p >= 0:
        last = mem.filled[mm.nf - 1]
        mem.filled[p] = last
        mem.fpos[last] = p
        mem.fpos[e] = -1
        mm.nf -= 1
    mem.CT[e] = -1


@njit(cache=True)
def _compare(ca, mem, pp, base, j, s, r, s2, terminal):
    """Compare a new transition with its slot's remembered ones; drop the stale ones.

    Displacements are compared in normalized units against ``surprise`` times the
    world's typical within-slot mismatch (``spread[0]``, a running mean of the squared
    mismatches that were not surprising), so the threshold carries no world's units.
    Each surprising transition adds one sample, its mean mismatch, to action j's shift
    statistics (after a drop its slot holds only new entries: one sample per slot and
    change). Returns True on a surprise.
    """
    m = pp.memory
    d = s.size
    factor = ca.factor
    sp = mem.spread
    st = mem.shift[j]
    dsum = mem.dsum
    for i in range(d):
        dsum[i] = 0.0
    surprised = False
    compared = 0
    moved = 0
    for t in range(m):
        e = base + t
        if mem.stamp[e] == 0:
            continue
        stale = mem.TT[e] != terminal
        if not stale and pp.surprise_reward > 0.0:
            stale = abs(mem.TR[e] - r) > pp.surprise_reward
        if not stale and pp.surprise2 > 0.0 and not terminal:
            compared += 1
            dd = 0.0
            for i in range(d):
                diff = ((s2[i] - s[i]) - (mem.TS2[e, i] - mem.TS[e, i])) * factor[i]
                dd += diff * diff
            if sp[1] >= WARM and dd > pp.surprise2 * sp[0] and dd > TINY:
                stale = True
                moved += 1
                for i in range(d):
                    dsum[i] += ((s2[i] - s[i]) - (mem.TS2[e, i] - mem.TS[e, i])) * factor[i]
            else:
                sp[1] += 1.0
                sp[0] += (dd - sp[0]) / min(sp[1], SPREAD_WINDOW)
        if stale:
            _drop(mem, e)
            surprised = True
    if compared > 0:
        st[0] += 1.0
    if surprised:
        mem.slot_t[base // m] = mem.meta[0].clock
    if moved > 0:
        st[1] += 1.0
        ring = mem.sring[j]
        R = ring.size - 1
        p = ring[R] % R
        ring[p] = mem.meta[0].clock  # the clocks of the last R surprises
        ring[R] += 1
        for i in range(d):
            mu = dsum[i] / moved
            st[3 + i] += mu
            st[3 + d + i] += mu * mu
            if pp.since_change:
                mem.svec[j, p, i] = mu
    return surprised


@njit(cache=True)
def _maybe_shift(ca, mem, pp, j):
    """Shift action j's older remembered transitions when most of its comparisons
    everywhere disagree by one consistent displacement (a reversed or weaker engine):
    s' += the mean mismatch, for the entries remembered before the first surprise."""
    st = mem.shift[j]
    n = st[1]
    if pp.shift_min <= 0 or n < pp.shift_min or n < SHIFT_SHARE * st[0]:
        return
    d = ca.factor.size
    t0 = _change_start(mem.sring[j])
    mu = np.empty(d)
    mean2 = 0.0
    var = 0.0
    now = mem.meta[0].clock
    awaited = pp.since_change and _awaited(mem, j, now)
    if awaited:  # a swap's partner: since the change (mu is then the median already)
        var = _since(mem, j, t0, mu)[1]
        for i in range(d):
            mean2 += mu[i] * mu[i]
    else:
        for i in range(d):
            mu[i] = st[3 + i] / n
            mean2 += mu[i] * mu[i]
            var += st[3 + d + i] / n - mu[i] * mu[i]
    if var > 0.25 * mean2 or mean2 <= pp.surprise2 * mem.spread[0]:
        _decay_shift(st, 0.0)  # a local change: surprise drops its entries, no shift
        return
    if pp.since_change and not awaited:  # by how much: the median since the change
        _since(mem, j, t0, mu)
    m = pp.memory
    N = ca.Q.shape[1]
    if now - mem.remap_t[N, 0] > REMAP_WINDOW:  # a new change: the actions' old effects
        _old_effects(ca, mem, pp, t0)
        mem.remap_t[N, 0] = now
    if pp.remap and _remap(ca, mem, pp, j, mu, now, t0):
        mem.spread[2] += 1.0
        _decay_shift(st, 0.0)
        return
    for q in range(mem.meta[0].nf):
        e = mem.filled[q]
        if (e // m) % N != j or mem.TT[e] or mem.stamp[e] >= t0 or mem.slot_t[e // m] >= t0:
            continue  # new, or in a slot whose old entries a surprise dropped: new
        for i in range(d):
            mem.TS2[e, i] += mu[i] / ca.factor[i]
        mem.CT[e] = -1
    _drop_retired(mem, pp, N, j, t0)
    mem.spread[2] += 1.0
    _decay_shift(st, 0.0)


@njit(cache=True)
def _change_start(ring):
    """The clock of the oldest surprise in the newest dense run of an action's surprises
    (consecutive ones at most SURPRISE_GAP remembered transitions apart)."""
    R = ring.size - 1
    k = min(ring[R], R)
    t0 = ring[(ring[R] - 1) % R]
    for q in range(2, k + 1):
        t = ring[(ring[R] - q) % R]
        if t0 - t > SURPRISE_GAP:
            break
        t0 = t
    return t0


@njit(cache=True)
def _since(mem, j, t0, out):
    """The median (per coordinate) of action j's surprise samples (``svec``) remembered at
    or after clock ``t0`` into ``out``: robust to the few unrelated surprises a dense run
    can still hold. Returns how many samples there were and the median of their squared
    distances to it (a robust variance)."""
    ring = mem.sring[j]
    R = ring.size - 1
    k = 0
    while k < min(ring[R], R) and ring[(ring[R] - k - 1) % R] >= t0:
        k += 1
    out[:] = 0.0
    if k == 0:
        return 0, 0.0
    v = np.empty((k, out.size))
    for q in range(k):
        v[q] = mem.svec[j, (ring[R] - q - 1) % R]
    for i in range(out.size):
        out[i] = np.median(v[:, i])
    dd = np.zeros(k)
    for q in range(k):
        for i in range(out.size):
            dd[q] += (v[q, i] - out[i]) ** 2
    return k, np.median(dd)


@njit(cache=True)
def _awaited(mem, j, now):
    """Does another action's shift wait for j's (a swap), within REMAP_WINDOW?"""
    rt = mem.remap_t
    for k in range(rt.shape[0] - 1):
        if k != j and rt[k, 1] == j and now - rt[k, 0] <= REMAP_WINDOW:
            return True
    return False


@njit(cache=True)
def _old_effects(ca, mem, pp, t0):  # noqa: C901 numba kernel
    """``effects[j, j']``: the mean, over the cases remembering both, of the difference
    between the displacements of actions j' and j, from entries older than ``t0``."""
    m = pp.memory
    N = ca.Q.shape[1]
    d = ca.factor.size
    eff = mem.effects
    eff[:] = 0.0
    cnt = np.zeros((N, N))
    mean = np.zeros((N, d))
    has = np.zeros(N, dtype=np.bool_)
    for c in range(ca.meta[0].n):
        for j in range(N):
            k = 0
            for i in range(d):
                mean[j, i] = 0.0
            for t in range(m):
                e = (c * N + j) * m + t
                if mem.stamp[e] == 0 or mem.stamp[e] >= t0 or mem.TT[e]:
                    continue
                if mem.slot_t[c * N + j] >= t0:
                    continue
                k += 1
                for i in range(d):
                    mean[j, i] += (mem.TS2[e, i] - mem.TS[e, i]) * ca.factor[i]
            has[j] = k > 0
            for i in range(d):
                mean[j, i] /= max(k, 1)
        for j in range(N):
            for jj in range(N):
                if has[j] and has[jj] and j != jj:
                    cnt[j, jj] += 1.0
                    for i in range(d):
                        eff[j, jj, i] += mean[jj, i] - mean[j, i]
    for j in range(N):
        for jj in range(N):
            for i in range(d):
                eff[j, jj, i] /= max(cnt[j, jj], 1.0)


@njit(cache=True)
def _remap(ca, mem, pp, j, mu, now, t0):
    """If action j's consistent mismatch is what another action j' used to do differently
    (j now acts as j' did) and j' shifted just before the other way, the two swapped
    (inverted controls): they swap the values they had at j''s shift, and their entries
    from before the change are dropped (the swapped values carry what they taught; kept,
    they would replay the old policy's actions). Returns True when they swapped."""
    N = ca.Q.shape[1]
    d = ca.factor.size
    best = -1
    bd = pp.surprise2 * mem.spread[0]
    for jj in range(N):
        if jj == j:
            continue
        dd = 0.0
        for i in range(d):
            diff = mu[i] - mem.effects[j, jj, i]
            dd += diff * diff
        if dd <= bd:
            bd = dd
            best = jj
    if best < 0:
        return False
    Q = ca.Q
    nc = ca.meta[0].n
    rt = mem.remap_t
    if rt[best, 1] == j and now - rt[best, 0] <= REMAP_WINDOW:
        # j' shifted just before and does what j did: the actions swapped their effects,
        # so they swap the values they had then (the snapshot taken at j''s shift)
        for c in range(nc):
            if np.isnan(mem.qsnap[c, j]) or np.isnan(mem.qsnap[c, best]):  # a case newer
                v = Q[c, j]  # than the snapshot (since_change): its own values, swapped
                Q[c, j] = Q[c, best]
                Q[c, best] = v
                continue
            Q[c, j] = mem.qsnap[c, best]
            Q[c, best] = mem.qsnap[c, j]
        rt[best, 1] = -1
        if pp.since_change:  # a swap from the snapshot (N * N + pair), for the average
            rt[N, 1] = N * N + j * N + best
            rt[N, 2] = np.int64(mem.spread[2] + mem.spread[3]) + 2
        _drop_old(mem, pp, N, j, best, t0, rt[best, 2])
        mem.spread[3] += 1.0
        return True
    t0_best = min(t0, _change_start(mem.sring[best]))
    if _partner_agrees(mem, pp, j, best, d, t0_best):
        # j' already shows the mirrored change (its surprises are too few for its own
        # shift): the actions swapped, swap their values now
        for c in range(nc):
            v = Q[c, j]
            Q[c, j] = Q[c, best]
            Q[c, best] = v
        if pp.since_change:  # the pair and the change count after it, for the average
            rt[N, 1] = j * N + best
            rt[N, 2] = np.int64(mem.spread[2] + mem.spread[3]) + 2
        _drop_old(mem, pp, N, j, best, t0_best, t0)
        _decay_shift(mem.shift[best], 0.0)
        rt[best, 1] = -1
        rt[j, 1] = -1
        mem.spread[3] += 1.0
        return True
    # wait for j' (it may still do what it did): keep both columns as they are now
    for c in range(nc):
        mem.qsnap[c, j] = Q[c, j]
        mem.qsnap[c, best] = Q[c, best]
    rt[j, 0] = now
    rt[j, 1] = best
    rt[j, 2] = t0
    if pp.since_change:
        mem.qsnap[nc:, j] = np.nan  # cases stored while j waits have no snapshot
        mem.qsnap[nc:, best] = np.nan
        rt[N, 1] = -2 - (j * N + best)  # a shift that waits for its partner (the average
        rt[N, 2] = np.int64(mem.spread[2] + mem.spread[3]) + 1  # keeps a snapshot too)
    return False


@njit(cache=True)
def _partner_agrees(mem, pp, j, jj, d, t0):
    """Do the surprises of jj (``SWAP_EVIDENCE`` of them at least; with ``since_change``
    those since clock ``t0``) agree, on average, with the mirror of j's change, i.e. does
    jj now do what j did (``effects[jj, j]``)?"""
    mu = np.empty(d)
    if pp.since_change:
        n = float(_since(mem, jj, t0, mu)[0])
    else:
        sp = mem.shift[jj]
        n = sp[1]
        for i in range(d):
            mu[i] = sp[3 + i] / max(n, TINY)
    if n < SWAP_EVIDENCE:
        return False
    dd = 0.0
    ee = 0.0
    for i in range(d):
        want = mem.effects[jj, j, i]
        diff = mu[i] - want
        dd += diff * diff
        ee += want * want
    return ee > 0.0 and dd <= SWAP_AGREE * ee


@njit(cache=True)
def _drop_old(mem, pp, N, j, jj, t0, t0_jj):
    """Drop the entries of j remembered before ``t0`` and of jj before ``t0_jj``."""
    m = pp.memory
    q = 0
    while q < mem.meta[0].nf:
        e = mem.filled[q]
        a = (e // m) % N
        if (a == j and mem.stamp[e] < t0) or (a == jj and mem.stamp[e] < t0_jj):
            _drop(mem, e)  # swap-removes: the filled list's last entry comes to q
        else:
            q += 1
    _drop_retired(mem, pp, N, j, t0)
    _drop_retired(mem, pp, N, jj, t0_jj)


@njit(cache=True)
def _stale_reward(mem, e, m, bonus):
    """Entry ``e``'s reward plus the Dyna-Q+ bonus ``bonus * sqrt(tau)``, ``tau`` the
    transitions remembered since its case-action (``m`` entries a slot) was last taken."""
    b0 = (e // m) * m
    newest = 0
    for t in range(m):
        newest = max(newest, mem.stamp[b0 + t])
    return mem.TR[e] + bonus * np.sqrt(max(mem.meta[0].clock - newest, 0))


@njit(cache=True)
def _retire_aged(mem, max_age):
    """Retire every entry remembered more than ``max_age`` transitions ago: it is no
    longer replayed, yet it is still compared with new transitions and still counts for
    the actions' effects (a remap needs them)."""
    mm = mem.meta[0]
    now = mm.clock
    q = 0
    while q < mm.nf:
        e = mem.filled[q]
        if now - mem.stamp[e] > max_age:
            _unlist(mem, e)  # swap-removes: the filled list's last entry comes to q
        else:
            q += 1


@njit(cache=True)
def _drop_retired(mem, pp, N, j, t0):
    """Drop action j's retired entries remembered before ``t0`` (after a detected change
    of j: not replayed, they would only surprise again). Only j's slots are visited: the
    m entries of each case-action owner * N + j, in the order of e."""
    if pp.max_age <= 0:
        return
    m = pp.memory
    stamp, fpos = mem.stamp, mem.fpos
    for cj in range(j, stamp.size // m, N):
        for e in range(cj * m, cj * m + m):
            if stamp[e] != 0 and fpos[e] < 0 and stamp[e] < t0:
                _drop(mem, e)


@njit(cache=True)
def _decay_shift(st, keep):
    for i in range(st.size):
        if i != 2:
            st[i] *= keep
