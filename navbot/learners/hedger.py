"""HEDGER (Smart & Kaelbling, ICML 2000): instance-based Q-learning, without its optimizations.

The learner stores ``(s, a, q)`` points in the joint state-action space. A query
``x = (s, a)`` is predicted by locally weighted regression (LWR) over its nearest stored
points, guarded by the independent variable hull (IVH) test; training is one-step
Q-learning that stores the new point and moves the neighbours towards it. As in the paper's
comparison (Gourdin & Sigaud, Fig. 2) there is no prioritized sweeping, no episode replay.

Choices where the published description is open (reference.md section 3; not verified
against the paper) -- each one is a config field:

- Normalisation: every state dimension is scaled by its range to [0, 1]; the action is
  scaled the same way (Discrete actions through their ``values``, else their indices) and
  then multiplied by ``action_weight``, which sets how far apart actions are in the joint
  space. With the default 1.0 the three Mountain-Car actions lie 0.5 apart, i.e. five
  bandwidths: neighbours of a query are nearly always points of the same action.
- Neighbour set: the ``k`` nearest points no farther than ``max_distance`` (Smart's LWR
  distance threshold D). Fewer than ``min_points`` of them (Smart's LWR minimum set size)
  gives the default value ``q_default``.
- IVH: built on the unweighted design ``[1, x_i]`` of the neighbour set (Cook's hull with
  the intercept). The query is inside when ``x^T (X^T X)^-1 x <= max_i v_ii``; a tiny
  ridge ``1e-9`` on the slope terms keeps ``X^T X`` invertible when a column is constant
  (e.g. all neighbours share one action), which correctly puts any other action outside.
- LWR: Gaussian weights ``exp(-(d / bandwidth)^2)``, a local linear model centred at the
  query, weights normalised to sum 1, ridge ``ridge`` on the slopes only (not the
  intercept, so it does not shrink the prediction towards 0).
- Default value: ``q_default = -100``, the pessimistic bound ``-1 / (1 - gamma)`` under
  -1 rewards, so the greedy policy trusts the regression wherever it has one and explores
  through ``epsilon``. With the optimistic ``q_default = 0`` (and ``alpha = 0.5``) the
  greedy policy keeps steering into "don't know" state-actions: on Mountain-Car it
  plateaued near 150 steps, against about 60 for the default (docs/notes/
  issue-4-baselines.md). ``alpha = 1`` stores the full one-step target.
- Bounds: when ``gamma < 1`` predictions are clipped to
  ``[min(0, r_min) / (1 - gamma), max(0, r_max) / (1 - gamma)]`` from the rewards seen, so
  an extrapolating regression cannot run away (Smart uses reward bounds of this kind; the
  exact form is ours).
- Training (Smart's Algorithm 2): ``q_new = q_t + alpha (r + gamma max_a' q(s', a') - q_t)``;
  the point ``(s, a, q_new)`` is stored at every step (``novelty_radius = 0``; a positive
  radius skips points that close to an existing one, then only the neighbours move); each
  point used in the prediction of ``q_t`` moves by ``alpha kappa_i (q_new - q_i)``, with
  ``kappa_i`` its unnormalised Gaussian weight. A default-valued prediction used no points,
  so it moves none.
- Greedy action: Discrete -- every action is evaluated. Box -- a uniform grid of
  ``action_candidates`` values per dimension, then one finer grid of the same size spanning
  one coarse step either side of the best (a two-stage search; ties go to the first).
  While exploring, ties are broken at random and an ``epsilon`` fraction of actions is
  uniform random.
- Neighbour index: a static ``scipy.spatial.cKDTree`` over the older points plus a
  brute-force scan of the recent buffer; the tree is rebuilt when the buffer exceeds
  ``max(256, 4 sqrt(n))`` points (amortised O(sqrt n) per insertion instead of a full
  O(n) scan), and before any large batch query (evaluation), which then sees an empty
  buffer.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from navbot.config import check, setting
from navbot.learners.base import Learner, rng_from_state_array, rng_state_array
from navbot.spaces import Box, Discrete, check_array

__all__ = ["HedgerConfig", "Hedger", "GrowingIndex"]

MAX_K = 1024  # neighbours per prediction
MAX_CANDIDATES = 4096  # Box action candidates per search stage


@dataclass
class HedgerConfig:
    k: int = setting(12, lo=1, hi=MAX_K)
    """neighbours retrieved for one LWR prediction (the k nearest within max_distance)"""
    min_points: int = setting(5, lo=1)
    """LWR minimum set size: fewer neighbours within max_distance give q_default"""
    max_distance: float = setting(0.3, lo=0.0, lo_open=True)
    """LWR distance threshold D in normalized joint units"""
    bandwidth: float = setting(0.1, lo=0.0, lo_open=True)
    """Gaussian LWR bandwidth h in normalized joint units"""
    ridge: float = setting(1e-3, lo=0.0)
    """ridge regularisation of the LWR slopes (weights normalised to sum 1)"""
    q_default: float = -100.0
    """value predicted outside the IVH or with too few points (-100 = -1 / (1 - gamma))"""
    alpha: float = setting(1.0, lo=0.0, lo_open=True, hi=1.0)
    """Q-learning step size, also the neighbour update rate"""
    gamma: float = setting(0.99, lo=0.0, hi=1.0)
    """discount factor"""
    epsilon: float = setting(0.05, lo=0.0, hi=1.0)
    """probability of a uniform random action while exploring"""
    action_weight: float = setting(1.0, lo=0.0, lo_open=True)
    """scale of the range-normalized action in the joint distance"""
    action_candidates: int = setting(9, lo=2)
    """coarse (and fine) grid size per action dimension for a Box action search"""
    novelty_radius: float = setting(0.0, lo=0.0)
    """store a point only if no stored point is this close (0 = store at every step)"""

    def __post_init__(self) -> None:
        check(self, "hedger")  # types and the bounds above
        if self.min_points > self.k:
            raise ValueError(f"hedger min_points ({self.min_points}) must not exceed k ({self.k})")


class GrowingIndex:
    """k-nearest-neighbour search over a growing point set (points never move).

    A static cKDTree covers ``points[:n_tree]``; the recent ``points[n_tree:n]`` are scanned
    by brute force. Ties in distance go to the lower index, so results are deterministic.
    """

    def __init__(self, dim: int, capacity: int = 1024):
        self.dim = int(dim)
        self.points = np.zeros((max(int(capacity), 16), self.dim))
        self.n = 0
        self.n_tree = 0
        self.tree: cKDTree | None = None
        self.rebuilds = 0

    def add(self, z: np.ndarray) -> int:
        if self.n == len(self.points):
            grown = np.zeros((2 * len(self.points), self.dim))
            grown[: self.n] = self.points[: self.n]
            self.points = grown
        self.points[self.n] = z
        self.n += 1
        if self.n - self.n_tree > max(256, 4 * math.isqrt(self.n)):
            self.rebuild()
        return self.n - 1

    def rebuild(self) -> None:
        if self.n_tree == self.n:
            return
        self.tree = cKDTree(self.points[: self.n].copy(), balanced_tree=False)
        self.n_tree = self.n
        self.rebuilds += 1

    def reset_to(self, points: np.ndarray, n_tree: int) -> None:
        """Restore ``points`` with the tree over the first ``n_tree`` (as when saved)."""
        if not 0 <= n_tree <= len(points):
            raise ValueError(f"n_tree must lie in [0, {len(points)}], got {n_tree}")
        self.points = np.zeros((max(16, 2 * len(points)), self.dim))
        self.points[: len(points)] = points
        self.n = n_tree
        self.n_tree = 0
        self.tree = None
        self.rebuild()
        self.n = len(points)

    def query(self, zs: np.ndarray, k: int, max_distance: float = np.inf):
        """The ``k`` nearest points within ``max_distance`` of each row of ``zs``.

        Returns ``(dist, idx)`` of shape ``(m, k)``, sorted by distance; missing entries have
        ``dist = inf`` and ``idx = -1``.
        """
        zs = np.asarray(zs, dtype=np.float64).reshape(-1, self.dim)
        m = len(zs)
        if m * (self.n - self.n_tree) > 64 * 1024:
            self.rebuild()
        parts_d, parts_i = [], []
        if self.tree is not None and self.n_tree > 0:
            kt = min(k, self.n_tree)
            d, i = self.tree.query(zs, k=kt, distance_upper_bound=max_distance)
            i = np.where(np.isfinite(d.reshape(m, kt)), i.reshape(m, kt), -1)
            # recompute with the buffer's formula: results must not depend on which part
            # of the index holds a point (a restored learner rebuilds the tree)
            diff = zs[:, None, :] - self.points[np.maximum(i, 0)]
            d = np.where(i >= 0, np.sqrt((diff**2).sum(axis=2)), np.inf)
            parts_d.append(d)
            parts_i.append(i)
        nb = self.n - self.n_tree
        if nb > 0:
            buf = self.points[self.n_tree : self.n]
            d = np.sqrt(((zs[:, None, :] - buf[None, :, :]) ** 2).sum(axis=2))
            i = np.broadcast_to(np.arange(self.n_tree, self.n), (m, nb))
            d = np.where(d <= max_distance, d, np.inf)
            if nb > k:
                sel = np.argpartition(d, k - 1, axis=1)[:, :k]
                d = np.take_along_axis(d, sel, axis=1)
                i = np.take_along_axis(i, sel, axis=1)
            i = np.where(np.isfinite(d), i, -1)
            parts_d.append(d)
            parts_i.append(i)
        if not parts_d:
            return np.full((m, k), np.inf), np.full((m, k), -1, dtype=np.int64)
        d = parts_d[0] if len(parts_d) == 1 else np.concatenate(parts_d, axis=1)
        i = parts_i[0] if len(parts_i) == 1 else np.concatenate(parts_i, axis=1)
        # stable sort: equal distances keep tree order, then buffer order (deterministic)
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        d = np.take_along_axis(d, order, axis=1)
        i = np.take_along_axis(i, order, axis=1).astype(np.int64)
        if d.shape[1] < k:
            pad = k - d.shape[1]
            d = np.pad(d, ((0, 0), (0, pad)), constant_values=np.inf)
            i = np.pad(i, ((0, 0), (0, pad)), constant_values=-1)
        return d, i


class Hedger(Learner):
    name = "hedger"

    def __init__(self, observation_space: Box, action_space, config: HedgerConfig, seed: int):
        super().__init__(observation_space, action_space, config, seed)
        c = config
        if isinstance(action_space, Discrete):
            vals = np.asarray(action_space.values or range(action_space.n), dtype=np.float64)
            span = vals.max() - vals.min()
            self._action_z = (vals - vals.min()) / (span if span > 0 else 1.0) * c.action_weight
            self.action_dim = 1
            self.candidates = None
        else:
            self.action_dim = action_space.dim
            if c.action_candidates**self.action_dim > MAX_CANDIDATES:
                raise ValueError(
                    f"hedger action_candidates={c.action_candidates} over {self.action_dim} "
                    f"action dimensions makes more than {MAX_CANDIDATES} candidates"
                )
            axes = [np.linspace(0.0, 1.0, c.action_candidates)] * self.action_dim
            self.candidates = np.array(list(itertools.product(*axes)))
        self.dim = observation_space.dim + self.action_dim
        self.index = GrowingIndex(self.dim)
        self.q = np.zeros(1024)
        self.r_min = np.inf
        self.r_max = -np.inf
        self.updates = 0
        self.defaults = 0
        self.predictions = 0

    # -- coordinates -------------------------------------------------------------------
    def _zs(self, states: np.ndarray) -> np.ndarray:
        box = self.observation_space
        return (np.asarray(states, dtype=np.float64) - box.low) / box.span

    def _za(self, actions) -> np.ndarray:
        """Normalized action coordinates, shape (n, action_dim)."""
        if self.candidates is None:
            return self._action_z[np.asarray(actions, dtype=np.int64).reshape(-1)][:, None]
        box = self.action_space
        a = np.asarray(actions, dtype=np.float64).reshape(-1, self.action_dim)
        return (a - box.low) / box.span * self.config.action_weight

    def _action_from_unit(self, u: np.ndarray) -> np.ndarray:
        box = self.action_space
        return box.low + np.clip(u, 0.0, 1.0) * box.span

    def _check_state(self, name: str, s) -> np.ndarray:
        return check_array(name, s, self.observation_space.shape)

    def _check_action(self, a):
        if self.candidates is None:
            return self.action_space.check("action", a)
        return check_array("action", np.reshape(a, -1), self.action_space.shape)

    # -- prediction --------------------------------------------------------------------
    def _predict(self, x: np.ndarray):
        """HEDGER prediction at joint points ``x`` (m, dim): ``(q, idx, kappa)``.

        ``idx``/``kappa`` (m, k) are the points used and their unnormalised Gaussian weights
        (idx -1 and kappa 0 where a point is missing or the prediction is the default).
        """
        c = self.config
        m = len(x)
        if self.index.n == 0:
            return (
                np.full(m, float(c.q_default)),
                np.full((m, c.k), -1, dtype=np.int64),
                np.zeros((m, c.k)),
            )
        dist, idx = self.index.query(x, c.k, c.max_distance)
        valid = idx >= 0
        count = valid.sum(axis=1)
        safe = np.where(valid, idx, 0)
        dx = (self.index.points[safe] - x[:, None, :]) * valid[:, :, None]
        X = np.concatenate([valid[:, :, None].astype(np.float64), dx], axis=2)  # (m, k, p)
        p = X.shape[2]
        Xt = X.transpose(0, 2, 1)
        # IVH: the query, centred at itself, is e0; inside iff G00 <= max_i v_ii
        G = np.linalg.inv(Xt @ X + 1e-9 * np.eye(p))
        v = np.where(valid, ((X @ G) * X).sum(axis=2), -np.inf)
        inside = G[:, 0, 0] <= v.max(axis=1) * (1.0 + 1e-9) + 1e-12
        kappa = np.where(valid, np.exp(-((dist / c.bandwidth) ** 2)), 0.0)
        wsum = kappa.sum(axis=1)
        ok = (count >= c.min_points) & inside & (wsum > 0)
        w = kappa / np.where(wsum > 0, wsum, 1.0)[:, None]
        Xtw = Xt * w[:, None, :]
        reg = (c.ridge + 1e-12) * np.eye(p)  # the floor keeps constant columns solvable
        reg[0, 0] = 1e-12
        A = Xtw @ X + reg
        b = Xtw @ (self.q[safe] * valid)[:, :, None]
        beta = np.linalg.solve(A, b)[:, 0, 0]
        lo, hi = self._bounds()
        q = np.where(ok, np.clip(beta, lo, hi), float(c.q_default))
        idx = np.where(ok[:, None] & valid, idx, -1)
        kappa = np.where(idx >= 0, kappa, 0.0)
        return q, idx, kappa

    def _bounds(self) -> tuple[float, float]:
        g = self.config.gamma
        if g >= 1.0 or not np.isfinite(self.r_min):
            return -np.inf, np.inf
        return min(0.0, self.r_min) / (1.0 - g), max(0.0, self.r_max) / (1.0 - g)

    def _q_grid(self, states: np.ndarray, refine: bool = True):
        """Q at each state for the action search: returns ``(q (n, N), actions)``.

        Discrete: ``actions`` are the indices ``0..N-1``. Box: the searched actions per
        state, shape (n, N, action_dim), in the action space's units.
        """
        zs = self._zs(states)
        n = len(zs)
        if self.candidates is None:
            za = self._action_z[:, None]
            N = len(za)
            x = np.concatenate([np.repeat(zs, N, axis=0), np.tile(za, (n, 1))], axis=1)
            q = self._predict(x)[0].reshape(n, N)
            return q, np.arange(N)
        c = self.config
        w = c.action_weight
        cand = self.candidates
        N = len(cand)
        x = np.concatenate([np.repeat(zs, N, axis=0), np.tile(cand * w, (n, 1))], axis=1)
        q = self._predict(x)[0].reshape(n, N)
        units = np.broadcast_to(cand, (n, N, self.action_dim))
        if refine:
            best = cand[np.argmax(q, axis=1)]  # (n, ad)
            step = 1.0 / (c.action_candidates - 1)
            fine = np.clip(best[:, None, :] + (cand[None] * 2 - 1) * step, 0.0, 1.0)
            xf = np.concatenate(
                [np.repeat(zs, N, axis=0), fine.reshape(-1, self.action_dim) * w], axis=1
            )
            qf = self._predict(xf)[0].reshape(n, N)
            q = np.concatenate([q, qf], axis=1)
            units = np.concatenate([units, fine], axis=1)
        return q, self._action_from_unit(units)

    # -- the interface -----------------------------------------------------------------
    def _random_action(self):
        if self.candidates is None:
            return int(self.rng.integers(self.action_space.n))
        box = self.action_space
        return self.rng.uniform(box.low, box.high)

    def act(self, state, explore: bool = True):
        s = self._check_state("state", state)
        if explore and self.rng.random() < self.config.epsilon:
            return self._random_action()
        q, actions = self._q_grid(s[None])
        q = q[0]
        if explore:
            ties = np.flatnonzero(q >= q.max() - 1e-12)
            j = int(ties[self.rng.integers(len(ties))]) if len(ties) > 1 else int(ties[0])
        else:
            j = int(np.argmax(q))
        return j if self.candidates is None else actions[0, j].copy()

    def learn(self, state, action, reward, next_state, terminal) -> float:
        c = self.config
        s = self._check_state("state", state)
        s2 = self._check_state("next_state", next_state)
        a = self._check_action(action)
        r = float(check_array("reward", reward, ()))
        self.r_min = min(self.r_min, r)
        self.r_max = max(self.r_max, r)
        x = np.concatenate(
            [self._zs(s[None]), self._za(a if self.candidates is not None else [a])], axis=1
        )
        self.predictions += 1  # training counters only: greedy queries leave no trace
        target = r
        if self.candidates is None and not terminal:
            # one batched prediction for (s, a) and every (s', a'); each query is independent
            z2 = np.repeat(self._zs(s2[None]), len(self._action_z), axis=0)
            x2 = np.concatenate([z2, self._action_z[:, None]], axis=1)
            q_all, idx, kappa = self._predict(np.concatenate([x, x2], axis=0))
            q_t, idx, kappa = q_all[:1], idx[:1], kappa[:1]
            target += c.gamma * float(q_all[1:].max())
        else:
            q_t, idx, kappa = self._predict(x)
            if not terminal:
                target += c.gamma * float(self._q_grid(s2[None])[0].max())
        self.defaults += int(idx[0, 0] < 0)
        delta = target - float(q_t[0])
        q_new = float(q_t[0]) + c.alpha * delta
        used = idx[0] >= 0
        self.q[idx[0, used]] += c.alpha * kappa[0, used] * (q_new - self.q[idx[0, used]])
        store = True
        if c.novelty_radius > 0 and self.index.n > 0:
            d, _ = self.index.query(x, 1, c.novelty_radius)
            store = not np.isfinite(d[0, 0])
        if store:
            j = self.index.add(x[0])
            if j >= len(self.q):
                grown = np.zeros(2 * len(self.q))
                grown[: len(self.q)] = self.q
                self.q = grown
            self.q[j] = q_new
        self.updates += 1
        return float(delta)

    def q_values(self, states) -> np.ndarray:
        """Q over the action search grid (Discrete: the actions; Box: the coarse grid)."""
        states = self.observation_space.check_batch("states", states)
        return self._q_grid(states, refine=False)[0]

    def greedy_actions(self, states) -> np.ndarray:
        states = self.observation_space.check_batch("states", states)
        q, actions = self._q_grid(states)
        best = np.argmax(q, axis=1)
        if self.candidates is None:
            return best.astype(np.int64)
        return actions[np.arange(len(states)), best]

    def stats(self) -> dict:
        n = self.index.n
        return {
            "items": n,
            "bytes": int(n * (self.dim + 1) * 8),
            "updates": self.updates,
            "default_fraction": self.defaults / max(self.predictions, 1),  # of Q(s, a) in learn
            "tree_rebuilds": self.index.rebuilds,
        }

    def get_state(self) -> dict[str, np.ndarray]:
        n = self.index.n
        return {
            "points": self.index.points[:n].copy(),
            "q": self.q[:n].copy(),
            "reward_range": np.array([self.r_min, self.r_max]),
            "counters": np.array(
                [
                    self.updates,
                    self.defaults,
                    self.predictions,
                    self.index.n_tree,
                    self.index.rebuilds,
                ],
                dtype=np.int64,
            ),
            "rng": rng_state_array(self.rng),
        }

    def set_state(self, state) -> None:
        missing = sorted({"points", "q", "reward_range", "counters", "rng"} - set(state))
        if missing:
            raise ValueError(f"hedger state lacks key(s) {missing}")
        pts = check_array("hedger points", state["points"])
        q = check_array("hedger q", state["q"])
        if pts.ndim != 2 or pts.shape[1] != self.dim or q.shape != (len(pts),):
            raise ValueError(
                f"hedger state has points {pts.shape} and q {q.shape}; expected (n, {self.dim})"
                " and (n,)"
            )
        counters = np.asarray(state["counters"], dtype=np.int64)
        if counters.shape != (5,):
            raise ValueError(f"hedger state counters must have shape (5,), got {counters.shape}")
        self.index.reset_to(pts, int(counters[3]))
        self.index.rebuilds = int(counters[4])
        self.q = np.zeros(max(1024, 2 * len(q)))
        self.q[: len(q)] = q
        r_min, r_max = (float(v) for v in np.asarray(state["reward_range"]).reshape(2))
        unset = r_min == np.inf and r_max == -np.inf  # no reward seen yet
        if not unset and not (-1e100 <= r_min <= r_max <= 1e100):
            raise ValueError(f"hedger reward_range must be [r_min, r_max], got {[r_min, r_max]}")
        self.r_min, self.r_max = r_min, r_max
        self.updates, self.defaults, self.predictions = (int(v) for v in counters[:3])
        self.rng = rng_from_state_array(state["rng"])
