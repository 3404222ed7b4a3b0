"""Thinning the case base when the budget guard widens its lengths (``CaseBasedConfig.thin``).

The budget guard (``navbot.learners.density``) widens ``tau_s``, ``Delta_s`` and
``sigma_s`` together, so new cases are stored more sparsely; the cases already stored stay
at the old spacing. With ``d`` inputs a widening by ``f`` then puts about ``f^d`` times
more cases in every active set (CartPole: 170 -> 400-800 after two widenings), which is
what a tick costs, and the old dense cases keep their own values where the new geometry
would have one case. Thinning makes the stored cases what the new geometry would have
stored:

1. Keep cases in the order they were stored (oldest first), each one only if no kept
   case lies within the new ``Delta_s`` in the new weighted metric (the insertion rule
   of the case base, replayed over the stored centres).
2. A removed case is absorbed by its nearest kept case (new metric): the kept case's
   planning memory takes the newest ``memory`` transitions of each grid action over
   itself and the cases it absorbed (the transitions are real; only their owner
   changes), and its "last taken" clocks the latest of theirs.
3. Values: ``"keep"`` leaves each kept case its own values; ``"fit"`` then fits them so
   that the new geometry's interpolation at every old centre matches the old geometry's
   there (a damped sparse least-squares correction, scipy's LSMR: deterministic), for
   the raw values and the greedy policy's averaged ones (``value_average``) alike.
   (Smoothing the kept values with the old kernel, then interpolating with the wider new
   one, smooths twice: measured further from the old function than "keep".)

``CaseBasedConfig.refit`` applies the same fit after every change of the geometry (the
learned weights' updates too): a weight update every 1,000 steps flipped the greedy
action at 1-13 % of the last 3,000 visited CartPole states, a widening at 8-20 %.

The result goes through the learner's own ``get_state``/``set_state``: the same arrays a
saved learner holds, so every index (hash grid, memory entries, active-set cache, the
trajectory ring) is rebuilt, the counters (updates, insertions) carry on, and nothing
random is involved: equal seeds give equal runs.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.linalg import lsmr

from navbot.learners.casebase import CaseBase

__all__ = ["THIN_MODES", "function_at_centres", "refit_values", "thin_cases"]

THIN_MODES = ("off", "keep", "fit")
#: the refit's least-squares damping (a pull toward the current values) and iteration cap
FIT_DAMP = 1e-2
FIT_ITERS = 200


def _select(cb: CaseBase, tau: float, delta: float, sigma: float, weights: np.ndarray):
    """``(kept old ids, absorber new index per old id)`` under the new geometry."""
    n = cb.n
    tmp = CaseBase(cb.low, cb.high, 1, tau, delta, sigma, weights=weights, capacity=max(16, n))
    S = cb.S[:n]
    kept: list[int] = []
    owner = np.full(n, -1, dtype=np.int64)
    zero = np.zeros((1, 1))
    for i in range(n):
        ids, d = tmp.neighbours(S[i])
        if ids.size and d.min() < delta:
            continue
        owner[i] = len(kept)
        kept.append(i)
        tmp.add_cases(S[i : i + 1], zero)
    for i in np.flatnonzero(owner < 0):
        ids, d = tmp.neighbours(S[i])  # a kept case lies within delta < tau
        owner[i] = ids[int(np.argmin(d))]
    return np.asarray(kept, dtype=np.int64), owner


def _interpolated(cb: CaseBase, values: np.ndarray) -> np.ndarray:
    """The case base's interpolated ``values`` at each of its own centres."""
    n = cb.n
    out = np.empty((n, values.shape[1]))
    for i in range(n):
        ids, w = cb.activation(cb.S[i])
        out[i] = w @ values[ids]
    return out


def _fit(cb: CaseBase, S: np.ndarray, targets: list[np.ndarray], arrays: list[np.ndarray]):
    """Each of ``arrays`` (the case base's rows) moves by the damped least-squares
    correction that makes its interpolation at the points ``S`` match ``targets``."""
    n = cb.n
    rows, cols, vals = [], [], []
    for i, s in enumerate(S):
        ids, w = cb.activation(s)
        rows.append(np.full(ids.size, i))
        cols.append(ids)
        vals.append(w)
    A = csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(len(S), n)
    )
    for q, t in zip(arrays, targets):
        r = t - A @ q[:n]
        for j in range(q.shape[1]):
            q[:n, j] += lsmr(A, r[:, j], damp=FIT_DAMP, maxiter=FIT_ITERS)[0]


def function_at_centres(L) -> tuple[np.ndarray, list[np.ndarray]]:
    """The learner's centres and its interpolated raw (and greedy, averaged) values there,
    under the current geometry: what ``refit_values`` restores after a change."""
    cb = L.cases
    n = cb.n
    q = cb.Q[:n]
    targets = [_interpolated(cb, q)]
    if L.average is not None:
        greedy = L.average.arrays(cb).Q[:n]  # rows past its m show the raw values
        targets.append(_interpolated(cb, greedy))
    return cb.S[:n].copy(), targets


def refit_values(L, snapshot: tuple[np.ndarray, list[np.ndarray]]) -> None:
    """Fit the case values (raw and averaged) so that the current geometry interpolates
    ``snapshot``'s values at its points (``function_at_centres`` before a change)."""
    S, targets = snapshot
    arrays = [L.cases.Q]
    if L.average is not None:
        n = L.cases.n
        avg = L.average.arrays(L.cases).Q  # the averaged rows, raw ones past its m
        arrays.append(avg)
        _fit(L.cases, S, targets, arrays)
        m = min(L.average.m, n)
        L.average.Q[m:n] = L.cases.Q[m:n]  # rows it has not averaged yet stay raw
        return
    _fit(L.cases, S, targets, arrays)


def _remap_memory(st: dict, kept, owner, n_actions: int, memory: int) -> None:
    """The planning memory's entries re-filed under the kept cases (in place on ``st``)."""
    N, m = n_actions, memory
    n_old, n_new = owner.size, kept.size
    stamp = st["memory_stamp"]
    slot_t = st["memory_slot_t"].reshape(n_old, N)
    new = {
        k: np.zeros((n_new * N * m, *st[f"memory_{k}"].shape[1:]), st[f"memory_{k}"].dtype)
        for k in ("TS", "TS2", "TA", "TR", "TT", "stamp")
    }
    cursor = np.zeros(n_new * N, dtype=np.int64)
    new_slot_t = np.zeros((n_new, N), dtype=np.int64)
    np.maximum.at(new_slot_t, owner, slot_t)
    where = np.full(n_old * N * m, -1, dtype=np.int64)  # old entry -> new entry (-1: lost)
    filled = []
    e_old = np.arange(n_old * N * m).reshape(n_old, N, m)
    order = np.argsort(owner, kind="stable")
    bounds = np.searchsorted(owner[order], np.arange(n_new + 1))
    lost = 0
    for k in range(n_new):
        group = order[bounds[k] : bounds[k + 1]]
        for j in range(N):
            es = e_old[group, j].ravel()
            es = es[stamp[es] != 0]
            if es.size > m:
                lost += es.size - m
            es = es[np.argsort(stamp[es], kind="stable")][-m:]  # the newest m, oldest first
            base = (k * N + j) * m
            dst = base + np.arange(es.size)
            for name, arr in new.items():
                arr[dst] = st[f"memory_{name}"][es]
            where[es] = dst
            cursor[k * N + j] = es.size
            filled.append(dst)
    st.update({f"memory_{k}": v for k, v in new.items()})
    st["memory_cursor"] = cursor
    st["memory_slot_t"] = new_slot_t.ravel()
    fl = np.concatenate(filled) if filled else np.zeros(0, dtype=np.int64)
    st["memory_filled"] = fl[np.argsort(new["stamp"][fl], kind="stable")]
    st["memory_qsnap"] = st["memory_qsnap"][kept]
    recent = st["memory_recent"].copy()
    rstamp = st["memory_recent_stamp"].copy()
    moved = where[recent]
    rstamp[moved < 0] = -1  # matches no entry's stamp: skipped by the replays
    recent[moved >= 0] = moved[moved >= 0]
    recent[moved < 0] = 0
    st["memory_recent"], st["memory_recent_stamp"] = recent, rstamp
    meta = st["memory_meta"].copy()
    meta[0] = fl.size  # nf
    meta[4] += lost  # dropped
    st["memory_meta"] = meta


def thin_cases(L, tau: float, delta: float, sigma: float, weights: np.ndarray, mode: str) -> int:
    """Set the learner ``L``'s case base to the lengths and weights given, thinned (module
    docstring); returns the number of cases removed."""
    if mode not in THIN_MODES[1:]:
        raise ValueError(f"thin must be one of {THIN_MODES}, got {mode!r}")
    cb = L.cases
    n = cb.n
    weights = np.asarray(weights, dtype=np.float64)
    kept, owner = _select(cb, tau, delta, sigma, weights)
    st = L.get_state()
    q = st["cases_q"]
    greedy = None
    if L.average is not None:
        m = int(st["average_meta"][0])
        greedy = q.copy()
        greedy[:m] = st["average_q"]
    snapshot = function_at_centres(L) if mode == "fit" else None
    q_new = q[kept]
    g_new = greedy[kept] if greedy is not None else None
    meta = st["cases_meta"].copy()
    meta[0] = kept.size
    st.update(
        cases_centres=st["cases_centres"][kept],
        cases_q=q_new,
        cases_last=st["cases_last"][kept],
        cases_meta=meta,
        cases_weights=weights.copy(),
        cases_lengths=np.array([tau, delta, sigma], dtype=np.float64),
    )
    if L.memory is not None:
        _remap_memory(st, kept, owner, L.n_actions, L.memory.memory)
    if g_new is not None:
        m_new = int(np.searchsorted(kept, int(st["average_meta"][0])))
        am = st["average_meta"].copy()
        am[0] = m_new
        st["average_q"] = g_new[:m_new]
        st["average_s"] = st["average_s"][kept[:m_new]]
        st["average_meta"] = am
    # rows matched to the cases by position: keep the kept cases' rows, in their order
    for key in ("refine_q", "budget_snap", "average_snap"):
        if key in st and len(st[key]):
            st[key] = st[key][kept[kept < len(st[key])]]
    L.set_state(st)
    if snapshot is not None:
        refit_values(L, snapshot)
    return int(n - kept.size)
