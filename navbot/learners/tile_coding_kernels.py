"""The numba kernels of tile-coding Sarsa(lambda) (``navbot.learners.tile_coding``).

Tile indices, the epsilon-greedy choice with splitmix64 draws, the act and learn steps and
batched Q, each one call; the learner calls ``_act``/``_learn`` through their compiled
entry points (``_act_fast``/``_learn_fast``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navbot.learners.entry_point import EntryPoint

__all__: list[str] = []


# -- numba kernels ---------------------------------------------------------------------
@njit(cache=True)
def _uniform(rs):
    """splitmix64: the next float in [0, 1) from the state ``rs[0]``."""
    x = rs[0] + np.uint64(0x9E3779B97F4A7C15)
    rs[0] = x
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return float(x >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _tiles(s, low, scale, offsets, strides, tiles, out):
    """The active tile of each tiling at ``s``, as indices into one action's weights.

    Returns False if ``s`` holds a NaN or an infinity.
    """
    n_til, d = offsets.shape
    per = strides[d]
    for k in range(d):
        if not math.isfinite(s[k]):
            return False
    for t in range(n_til):
        f = t * per
        for k in range(d):
            u = (s[k] - low[k]) * scale[k]
            u = min(max(u, 0.0), 1.0)
            c = int(math.floor(u * tiles + offsets[t, k]))
            f += min(c, tiles) * strides[k]
        out[t] = f
    return True


@njit(cache=True)
def _choose(w, feats, explore, epsilon, rs, q):
    """Epsilon-greedy (ties at random) if ``explore``, else the first best action.

    ``q`` is scratch space of one value per action.
    """
    n_act = w.shape[0]
    if explore and epsilon > 0.0 and _uniform(rs) < epsilon:
        return min(int(_uniform(rs) * n_act), n_act - 1)
    best = 0
    for a in range(n_act):
        v = 0.0
        for f in feats:
            v += w[a, f]
        q[a] = v
        if v > q[best]:
            best = a
    if not explore:
        return best
    top = q[best] - 1e-12
    n_ties = 0
    for a in range(n_act):
        if q[a] >= top:
            n_ties += 1
    if n_ties == 1:
        return best
    pick = min(int(_uniform(rs) * n_ties), n_ties - 1)
    for a in range(n_act):
        if q[a] >= top:
            if pick == 0:
                return a
            pick -= 1
    return best


@njit(cache=True)
def _act(w, s, low, scale, offsets, strides, tiles, nxt, mem, explore, epsilon, rs, feats, q):
    """One action at ``s``: the pending on-policy a' when ``s`` is its state, else a choice.

    Returns -1 if ``s`` is not finite. ``feats`` (2, tilings) and ``q`` are scratch space.
    """
    if not _tiles(s, low, scale, offsets, strides, tiles, feats[0]):
        return -1
    if explore and mem[0] == 1:
        same = True
        for k in range(s.shape[0]):
            if s[k] != nxt[k]:
                same = False
        if same:
            return mem[1]
    return _choose(w, feats[0], explore, epsilon, rs, q)


@njit(cache=True)
def _learn(
    w, z, live, s, a, r, s2, terminal, low, scale, offsets, strides, tiles, par, nxt, mem, rs,
    feats, q,
):  # fmt: skip
    """One Sarsa(lambda) step (see the module docstring); returns (delta, code).

    ``par`` = (alpha / tilings, gamma, lambda, epsilon, replacing). ``code`` 1 / 2: ``s`` /
    ``s2`` not finite (nothing changed). ``mem`` = (a' pending, a', live traces): on a
    non-terminal step the chosen a' and ``s2`` are kept in ``mem`` / ``nxt`` for the next
    ``act``. ``live[:mem[2]]`` lists the flat indices of the nonzero entries of ``z``, so
    a step costs O(nonzero traces), not O(weights), with the same arithmetic as dense
    traces (an entry that decays to exactly 0 leaves the list). ``feats`` (2, tilings) and
    ``q`` are scratch space.
    """
    f1, f2 = feats[0], feats[1]
    if not _tiles(s, low, scale, offsets, strides, tiles, f1):
        return 0.0, 1
    if not terminal and not _tiles(s2, low, scale, offsets, strides, tiles, f2):
        return 0.0, 2
    step, gamma, lam, epsilon = par[0], par[1], par[2], par[3]
    delta = r - _q_one(w, f1, a)
    mem[0] = 0
    if not terminal:
        a2 = _choose(w, f2, True, epsilon, rs, q)
        delta += gamma * _q_one(w, f2, a2)
        mem[0] = 1
        mem[1] = a2
        for k in range(s2.shape[0]):
            nxt[k] = s2[k]
    decay = gamma * lam
    zf = z.reshape(-1)
    wf = w.reshape(-1)
    n = 0
    for i in range(mem[2]):
        j = live[i]
        v = zf[j] * decay
        zf[j] = v
        if v != 0.0:
            live[n] = j
            n += 1
    base = a * w.shape[1]
    replacing = par[4] > 0.0
    for f in f1:
        j = base + f
        if zf[j] == 0.0:
            live[n] = j
            n += 1
        zf[j] = 1.0 if replacing else zf[j] + 1.0
    mem[2] = n
    g = step * delta
    for i in range(n):
        j = live[i]
        wf[j] += g * zf[j]
    return delta, 0


@njit(cache=True)
def _q_one(w, feats, a):
    v = 0.0
    for f in feats:
        v += w[a, f]
    return v


@njit(cache=True)
def _q_batch(w, S, low, scale, offsets, strides, tiles, out):
    """Q of every action at each row of ``S``; returns the first non-finite row or -1."""
    n_til = offsets.shape[0]
    feats = np.empty(n_til, dtype=np.int64)
    for i in range(S.shape[0]):
        if not _tiles(S[i], low, scale, offsets, strides, tiles, feats):
            return i
        for a in range(w.shape[0]):
            q = 0.0
            for f in feats:
                q += w[a, f]
            out[i, a] = q
    return -1


_act_fast = EntryPoint(_act)
_learn_fast = EntryPoint(_learn)
