"""Case-based Sarsa(lambda) (Santamaria, Sutton & Ram 1997): the original the paper simplified.

A case ``C_i = (s_i, Q_i, e_i, (a_j, q_ij, e_ij)_j)`` holds a state, an average value
``Q_i`` with its trace ``e_i``, and per-action values ``q_ij`` with traces ``e_ij`` over a
fixed action grid ``(a_j)``. Interpolation is the paper's eq. 5:

    Q(s, a) = sum_i w_i(s) [rho sum_j u_j(a) q_ij + (1 - rho) Q_i]

with ``w_i = Ks(d_i) / sum_m Ks(d_m)`` over the activated cases (``d_i < tau_s``) and
``u_j = Ka(d_j) / sum_m Ka(d_m)`` over the action grid. ``Q`` is linear in the case values,
so Sarsa(lambda) is the linear-function-approximation form: the gradient is
``dQ/dq_ij = w_i rho u_j`` and ``dQ/dQ_i = w_i (1 - rho)``.

Choices where the original is open (each one is a config field):

- Distance: Euclidean over range-normalized state dimensions (each divided by its span),
  optionally weighted per dimension (``state_weights``), as in the paper's model.
- Kernels: Gaussian ``K(d) = exp(-(d / width)^2 / 2)``; ``Ks`` with ``state_width``;
  ``Ka`` over normalized action distance with ``action_width``, where 0 means the nearest
  grid action only (an indicator, natural for Discrete actions).
- Case creation: a case is stored at the visited state ``s`` when no case lies within
  ``Delta_s`` (``delta_s``). Its values start at the current interpolation at ``s``
  (``q_ij = Q(s, a_j)`` from the cases already active, ``Q_i`` their weighted average)
  so that adding a case does not change Q; with no active case they start at ``q_init``
  (0: optimistic under -1 rewards).
- Traces: replacing by default, in the form for non-binary features
  ``e <- max(gamma lambda e, grad)``; ``traces="accumulating"`` gives ``e <- gamma lambda e
  + grad``. Traces are cleared at ``end_episode``.
- Step size: normalized (``normalized=True``): ``alpha`` is divided by ``|grad|^2`` of the
  current step, as in normalized LMS. With normalized kernel weights the plain gradient
  step moves Q by only about ``alpha delta / (active cases)``, which the team's prototype
  found far too slow (reference.md section 2); the simplified learner uses the same scaling.
- Sarsa is on-policy: ``learn(s, a, r, s2, terminal)`` picks ``a'`` for ``s2`` with the
  epsilon-greedy behaviour policy (before the update, as in Sutton & Barto), bootstraps on
  ``Q(s2, a')`` and remembers ``a'``; the next ``act(s2)`` returns that same ``a'``.
- Box actions: the action grid is ``action_bins`` values per dimension; the greedy action
  is the best grid action (the interpolated Q between grid points is not searched).
- Retrieval: the activated cases are the ``max_active`` nearest within ``tau_s``, found
  with HEDGER's ``GrowingIndex`` (same owner). The Gaussian kernels duplicate a few lines
  of ``navbot.learners.casebase`` instead of importing them, so this baseline stays
  self-contained. The state weights of ``s2`` are cached for the next step's ``s`` (valid
  until a case is added).
- Traces are dense arrays over all cases: the case base of Mountain-Car holds ~10^3 cases,
  so updating them all each step is cheaper than tracking a sparse trace set.
- Many agents (NavBrain): each agent has its own traces and its own remembered ``a'``;
  ``select_agent(key)`` makes one agent's current (the case values are shared), and
  ``end_episode`` clears only the current agent's traces.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass

import numpy as np

from navbot.config import check, setting
from navbot.learners.base import Learner, rng_from_state_array, rng_state_array
from navbot.learners.hedger import GrowingIndex
from navbot.spaces import Box, Discrete, check_array

__all__ = ["SarsaLambdaConfig", "SarsaLambda"]

TRACE_KINDS = ("replacing", "accumulating")
MAX_GRID = 2048  # grid actions
MAX_ACTIVE = 4096


@dataclass
class SarsaLambdaConfig:
    tau_s: float = setting(0.1, lo=0.0, lo_open=True)
    """activation radius: cases closer than this (normalized units) take part"""
    delta_s: float = setting(0.03, lo=0.0, lo_open=True)
    """density threshold: a case is stored when none lies within this distance"""
    state_width: float = setting(0.05, lo=0.0, lo_open=True)
    """width of the Gaussian state kernel Ks (normalized units)"""
    action_width: float = setting(0.0, lo=0.0)
    """width of the Gaussian action kernel Ka (normalized units); 0 = nearest grid action"""
    rho: float = setting(0.8, lo=0.0, hi=1.0)
    """eq. 5 mixing: weight of the per-action values q_ij against the case average Q_i"""
    alpha: float = setting(0.3, lo=0.0, lo_open=True, hi=1.0)
    """step size (divided by |grad|^2 when normalized)"""
    normalized: bool = True
    """normalized-LMS step: divide alpha by the squared gradient norm of the current step"""
    gamma: float = setting(0.99, lo=0.0, hi=1.0)
    """discount factor"""
    lam: float = setting(0.9, lo=0.0, hi=1.0)
    """trace decay lambda"""
    traces: str = setting("replacing", choices=TRACE_KINDS)
    """'replacing' (e = max(gamma lambda e, grad)) or 'accumulating' (e = gamma lambda e + grad)"""
    epsilon: float = setting(0.05, lo=0.0, hi=1.0)
    """probability of a uniform random action while exploring"""
    q_init: float = 0.0
    """values of a case created where no case is active (0 is optimistic)"""
    action_bins: int = setting(3, lo=2, hi=MAX_GRID)
    """grid actions per dimension when the action space is a Box"""
    max_active: int = setting(64, lo=1, hi=MAX_ACTIVE)
    """at most this many nearest cases are activated"""
    state_weights: list[float] = setting(default_factory=list, lo=0.0, lo_open=True)
    """per-dimension weights of the normalized distance (empty = all 1)"""

    def __post_init__(self) -> None:
        check(self, "sarsa-lambda")  # types and the bounds above
        if self.delta_s > self.tau_s:
            raise ValueError(
                f"sarsa-lambda delta_s ({self.delta_s}) must not exceed tau_s ({self.tau_s}): "
                "a new case must lie among the activated ones"
            )


class SarsaLambda(Learner):
    name = "sarsa-lambda"
    agent_memory = True

    def __init__(self, observation_space: Box, action_space, config: SarsaLambdaConfig, seed: int):
        super().__init__(observation_space, action_space, config, seed)
        c = config
        d = observation_space.dim
        if c.state_weights and len(c.state_weights) != d:
            raise ValueError(
                f"sarsa-lambda state_weights has {len(c.state_weights)} entries, the state "
                f"space {d} dimensions"
            )
        self._scale = np.asarray(c.state_weights or [1.0] * d) / observation_space.span
        n_grid = (
            action_space.n
            if isinstance(action_space, Discrete)
            else c.action_bins**action_space.dim
        )
        if n_grid > MAX_GRID:
            raise ValueError(f"sarsa-lambda action grid has {n_grid} actions, over {MAX_GRID}")
        if isinstance(action_space, Discrete):
            vals = np.asarray(action_space.values or range(action_space.n), dtype=np.float64)
            span = vals.max() - vals.min()
            self._grid_z = ((vals - vals.min()) / (span if span > 0 else 1.0))[:, None]
            self.action_grid = None
        else:
            axes = [
                np.linspace(lo, hi, c.action_bins)
                for lo, hi in zip(action_space.low, action_space.high)
            ]
            self.action_grid = np.array(list(itertools.product(*axes)))
            self._grid_z = (self.action_grid - action_space.low) / action_space.span
        self.n_actions = len(self._grid_z)
        self.index = GrowingIndex(d)
        self.q = np.zeros((256, self.n_actions))
        self.Qavg = np.zeros(256)
        self.e_q = np.zeros((256, self.n_actions))
        self.e_Q = np.zeros(256)
        self._next: tuple[np.ndarray, object] | None = None
        # per-agent traces: the current agent's live in e_q/e_Q/_next, the others here
        self._agent: int | str | None = None
        self._agents: dict = {}
        self._clean = True  # the current agent's traces are all zero
        self._wcache: tuple | None = None
        self.updates = 0

    @property
    def n_cases(self) -> int:
        return self.index.n

    # -- kernels and features ----------------------------------------------------------
    def _z(self, states: np.ndarray) -> np.ndarray:
        return (np.asarray(states, dtype=np.float64) - self.observation_space.low) * self._scale

    def _state_weights(self, states: np.ndarray):
        """Activated cases and normalized Ks weights: ``(idx (n, K), w (n, K))``."""
        c = self.config
        n = len(states)
        if self.n_cases == 0:
            return np.full((n, 1), -1, dtype=np.int64), np.zeros((n, 1))
        dist, idx = self.index.query(self._z(states), min(c.max_active, self.n_cases), c.tau_s)
        # strict activation d < tau_s; the index returns d <= tau_s
        idx = np.where(dist < c.tau_s, idx, -1)
        k = np.where(idx >= 0, np.exp(-0.5 * (dist / c.state_width) ** 2), 0.0)
        s = k.sum(axis=1, keepdims=True)
        return idx, k / np.where(s > 0, s, 1.0)

    def _action_weights(self, actions) -> np.ndarray:
        """Normalized Ka weights over the grid for a batch of actions, shape (n, N)."""
        if self.action_grid is None:
            j = np.asarray(actions, dtype=np.int64).reshape(-1)
            za = self._grid_z[j]
        else:
            box = self.action_space
            a = np.asarray(actions, dtype=np.float64).reshape(-1, box.dim)
            za = (a - box.low) / box.span
        d = np.sqrt(((za[:, None, :] - self._grid_z[None]) ** 2).sum(axis=2))
        aw = self.config.action_width
        if aw == 0:
            u = np.zeros_like(d)
            u[np.arange(len(d)), np.argmin(d, axis=1)] = 1.0
            return u
        k = np.exp(-0.5 * (d / aw) ** 2)
        return k / k.sum(axis=1, keepdims=True)

    def _q_all(self, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Q(s, a_j) for every grid action, shape (n, N), given the activated cases.

        With ``action_width = 0`` this is exact at the grid actions; otherwise each a_j is
        also smeared by Ka, and the grid Q-values are ``u @ per_case`` below.
        """
        c = self.config
        safe = np.maximum(idx, 0)
        per = c.rho * self.q[safe] + (1 - c.rho) * self.Qavg[safe][:, :, None]
        qs = (w[:, :, None] * per).sum(axis=1)  # (n, N): sum_i w_i [rho q_ij + (1-rho) Q_i]
        if self.config.action_width > 0:
            U = self._action_weights(
                self.action_grid if self.action_grid is not None else np.arange(self.n_actions)
            )
            # Q(s, a_j) = sum_i w_i [rho sum_m u_m(a_j) q_im + (1-rho) Q_i]
            avg = (w * self.Qavg[safe]).sum(axis=1)[:, None]
            qs = c.rho * (w[:, :, None] * self.q[safe]).sum(axis=1) @ U.T + (1 - c.rho) * avg
        return np.where((idx >= 0).any(axis=1)[:, None], qs, float(c.q_init))

    # -- case base ---------------------------------------------------------------------
    def _maybe_add_case(self, s: np.ndarray) -> None:
        c = self.config
        z = self._z(s[None])
        if self.n_cases > 0:
            d, _ = self.index.query(z, 1, c.delta_s)
            if d[0, 0] < c.delta_s:
                return
        idx, w = self._state_weights(s[None])
        if (idx >= 0).any():
            q0 = self._q_all(idx, w)[0]
            safe = np.maximum(idx[0], 0)
            Q0 = float((w[0] * self.Qavg[safe]).sum())
        else:
            q0 = np.full(self.n_actions, float(c.q_init))
            Q0 = float(c.q_init)
        i = self.index.add(z[0])
        if i >= len(self.q):
            for name in ("q", "Qavg", "e_q", "e_Q"):
                old = getattr(self, name)
                new = np.zeros((2 * len(old),) + old.shape[1:])
                new[: len(old)] = old
                setattr(self, name, new)
        self.q[i] = q0
        self.Qavg[i] = Q0

    # -- policy ------------------------------------------------------------------------
    def _grid_index(self, a) -> int:
        if self.action_grid is None:
            return int(a)
        return int(np.argmin(((self.action_grid - a) ** 2).sum(axis=1)))

    def _index_action(self, j: int):
        return int(j) if self.action_grid is None else self.action_grid[j].copy()

    def _weights_one(self, s: np.ndarray):
        """``_state_weights`` of one state, cached: learn's s2 is the next step's s."""
        key = (s.tobytes(), self.n_cases)
        if self._wcache is None or self._wcache[0] != key:
            self._wcache = (key, self._state_weights(s[None]))
        return self._wcache[1]

    def _behaviour(self, s: np.ndarray, explore: bool):
        if explore and self.rng.random() < self.config.epsilon:
            return self._index_action(int(self.rng.integers(self.n_actions)))
        q = self._q_all(*self._weights_one(s))[0]
        if explore:
            ties = np.flatnonzero(q >= q.max() - 1e-12)
            j = int(ties[self.rng.integers(len(ties))]) if len(ties) > 1 else int(ties[0])
        else:
            j = int(np.argmax(q))
        return self._index_action(j)

    def _check_action(self, a):
        if self.action_grid is None:
            return self.action_space.check("action", a)
        return check_array("action", np.reshape(a, -1), self.action_space.shape)

    # -- the interface -----------------------------------------------------------------
    def act(self, state, explore: bool = True):
        s = check_array("state", state, self.observation_space.shape)
        if explore and self._next is not None and np.array_equal(self._next[0], s):
            a = self._next[1]
            return a.copy() if isinstance(a, np.ndarray) else a
        return self._behaviour(s, explore)

    def learn(self, state, action, reward, next_state, terminal) -> float:
        c = self.config
        s = check_array("state", state, self.observation_space.shape)
        s2 = check_array("next_state", next_state, self.observation_space.shape)
        a = self._check_action(action)
        r = float(check_array("reward", reward, ()))
        self._maybe_add_case(s)
        idx, w = self._weights_one(s)
        idx, w = idx[0], w[0]
        act = idx >= 0
        idx, w = idx[act], w[act]
        u = self._action_weights([a] if self.action_grid is None else a[None])[0]
        g_q = c.rho * w[:, None] * u[None, :]  # dQ/dq_ij
        g_Q = (1 - c.rho) * w  # dQ/dQ_i
        q_sa = float((g_q * self.q[idx]).sum() + (g_Q * self.Qavg[idx]).sum())
        target = r
        self._next = None
        if not terminal:
            a2 = self._behaviour(s2, explore=True)
            self._next = (s2.copy(), a2)
            # a' is a grid action, where _q_all is exact for any action kernel
            q2 = float(self._q_all(*self._weights_one(s2))[0, self._grid_index(a2)])
            target += c.gamma * q2
        delta = target - q_sa
        self._clean = False
        decay = c.gamma * c.lam
        self.e_q *= decay
        self.e_Q *= decay
        if c.traces == "replacing":
            self.e_q[idx] = np.maximum(self.e_q[idx], g_q)
            self.e_Q[idx] = np.maximum(self.e_Q[idx], g_Q)
        else:
            self.e_q[idx] += g_q
            self.e_Q[idx] += g_Q
        step = c.alpha
        if c.normalized:
            norm = float((g_q**2).sum() + (g_Q**2).sum())
            step = c.alpha / norm if norm > 0 else 0.0
        n = self.n_cases
        self.q[:n] += step * delta * self.e_q[:n]
        self.Qavg[:n] += step * delta * self.e_Q[:n]
        self.updates += 1
        return float(delta)

    def end_episode(self) -> None:
        """Clear the current agent's traces (and its remembered a')."""
        self.e_q[:] = 0.0
        self.e_Q[:] = 0.0
        self._next = None
        self._clean = True

    def select_agent(self, key) -> None:
        """Make agent ``key``'s traces and remembered ``a'`` the current ones."""
        if key == self._agent and type(key) is type(self._agent):
            return
        if not self._clean:
            self._agents[self._agent] = (self.e_q, self.e_Q, self._next)
        cap = len(self.q)
        e_q, e_Q, nxt = self._agents.pop(key, (None, None, None))
        if e_q is None:
            e_q, e_Q, self._clean = np.zeros((cap, self.n_actions)), np.zeros(cap), True
        else:
            self._clean = False
            if len(e_q) < cap:  # cases were added while another agent was current
                e_q = np.concatenate([e_q, np.zeros((cap - len(e_q), self.n_actions))])
                e_Q = np.concatenate([e_Q, np.zeros(cap - len(e_Q))])
        self.e_q, self.e_Q, self._next, self._agent = e_q, e_Q, nxt, key

    def q_values(self, states) -> np.ndarray:
        states = self.observation_space.check_batch("states", states)
        return self._q_all(*self._state_weights(states))

    def greedy_actions(self, states) -> np.ndarray:
        best = np.argmax(self.q_values(states), axis=1)
        return best.astype(np.int64) if self.action_grid is None else self.action_grid[best]

    def stats(self) -> dict:
        n = self.n_cases
        per_case = self.observation_space.dim + 2 + 2 * self.n_actions  # s, Q, e, (q, e)_j
        return {
            "items": n,
            "bytes": int(n * per_case * 8),
            "updates": self.updates,
            "tree_rebuilds": self.index.rebuilds,
        }

    def get_state(self) -> dict[str, np.ndarray]:
        n = self.n_cases
        has_next = self._next is not None
        nxt_s = self._next[0] if has_next else np.zeros(self.observation_space.dim)
        nxt_a = (
            np.atleast_1d(np.asarray(self._next[1], dtype=np.float64))
            if has_next
            else np.zeros(1 if self.action_grid is None else self.action_space.dim)
        )
        return {
            "cases": self.index.points[:n].copy(),
            "q": self.q[:n].copy(),
            "Qavg": self.Qavg[:n].copy(),
            "e_q": self.e_q[:n].copy(),
            "e_Q": self.e_Q[:n].copy(),
            "next_state": nxt_s.copy(),
            "next_action": nxt_a,
            "counters": np.array(
                [self.updates, int(has_next), self.index.n_tree, self.index.rebuilds],
                dtype=np.int64,
            ),
            "rng": rng_state_array(self.rng),
            **self._agents_state(n),
        }

    def _agents_state(self, n: int) -> dict[str, np.ndarray]:
        """The other agents' traces, stacked: (A * n, N) and (A * n,), and their a'."""
        others = list(self._agents)
        d, ka = self.observation_space.dim, 1 if self.action_grid is None else self.action_space.dim
        e_q = np.zeros((len(others) * n, self.n_actions))
        e_Q = np.zeros(len(others) * n)
        nxt = np.zeros((len(others), 1 + d + ka))
        for i, key in enumerate(others):
            tq, tQ, tn = self._agents[key]
            m = min(n, len(tq))
            e_q[i * n : i * n + m] = tq[:m]
            e_Q[i * n : i * n + m] = tQ[:m]
            if tn is not None:
                nxt[i] = [1.0, *tn[0], *np.atleast_1d(np.asarray(tn[1], dtype=np.float64))]
        keys = {"current": self._agent, "others": others, "clean": self._clean}
        return {
            "agents": np.frombuffer(json.dumps(keys).encode(), dtype=np.uint8).copy(),
            "agent_e_q": e_q,
            "agent_e_Q": e_Q,
            "agent_next": nxt,
        }

    def _set_agents_state(self, state, n: int, cap: int) -> None:
        try:
            keys = json.loads(bytes(np.asarray(state["agents"], dtype=np.uint8)).decode())
            current, others, clean = keys["current"], keys["others"], keys["clean"]
        except (ValueError, UnicodeDecodeError, RecursionError, KeyError, TypeError) as exc:
            raise ValueError(f"sarsa-lambda agents state is not readable ({exc})") from exc
        ok_key = lambda k: k is None or (isinstance(k, int | str) and not isinstance(k, bool))  # noqa: E731
        if not (ok_key(current) and isinstance(others, list) and all(map(ok_key, others))):
            raise ValueError(f"sarsa-lambda agent keys must be ints or strs, got {keys!r}")
        if len(set(others)) != len(others) or current in others or not isinstance(clean, bool):
            raise ValueError(f"sarsa-lambda agent keys are inconsistent: {keys!r}")
        A = len(others)
        d, ka = self.observation_space.dim, 1 if self.action_grid is None else self.action_space.dim
        e_q = check_array("sarsa-lambda agent_e_q", state["agent_e_q"], (A * n, self.n_actions))
        e_Q = check_array("sarsa-lambda agent_e_Q", state["agent_e_Q"], (A * n,))
        nxt = check_array("sarsa-lambda agent_next", state["agent_next"], (A, 1 + d + ka))
        c = self.config
        top = 1.0 / (1.0 - c.gamma * c.lam) if c.gamma * c.lam < 1 else 1e6
        if min(e_q.min(initial=0), e_Q.min(initial=0)) < 0 or max(
            e_q.max(initial=0), e_Q.max(initial=0)
        ) > top * (1 + 1e-9):
            raise ValueError(f"sarsa-lambda agent traces must lie in [0, {top:g}]")
        self._agents = {}
        for i, key in enumerate(others):
            tq, tQ = np.zeros((cap, self.n_actions)), np.zeros(cap)
            tq[:n], tQ[:n] = e_q[i * n : (i + 1) * n], e_Q[i * n : (i + 1) * n]
            tn = None
            if nxt[i, 0]:
                s2, a = nxt[i, 1 : 1 + d].copy(), nxt[i, 1 + d :]
                tn = (s2, self._check_action(int(a[0]) if self.action_grid is None else a.copy()))
            self._agents[key] = (tq, tQ, tn)
        self._agent, self._clean = current, clean

    def set_state(self, state) -> None:
        keys = {"cases", "q", "Qavg", "e_q", "e_Q", "next_state", "next_action", "counters", "rng"}
        missing = sorted(keys - set(state))
        if missing:
            raise ValueError(f"sarsa-lambda state lacks key(s) {missing}")
        cases = check_array("sarsa-lambda state 'cases'", state["cases"])
        n = len(cases)
        shapes = {
            "cases": (n, self.observation_space.dim),
            "q": (n, self.n_actions),
            "Qavg": (n,),
            "e_q": (n, self.n_actions),
            "e_Q": (n,),
        }
        for k, shape in shapes.items():
            if np.shape(state[k]) != shape:
                raise ValueError(
                    f"sarsa-lambda state {k!r} has shape {np.shape(state[k])}, expected {shape}"
                )
        counters = np.asarray(state["counters"], dtype=np.int64)
        if counters.shape != (4,):
            raise ValueError(
                f"sarsa-lambda state counters must have shape (4,), got {counters.shape}"
            )
        self.index.reset_to(cases, int(counters[2]))
        self.index.rebuilds = int(counters[3])
        cap = max(256, 2 * n)
        for name in ("q", "Qavg", "e_q", "e_Q"):
            arr = check_array(f"sarsa-lambda state {name!r}", state[name])
            new = np.zeros((cap,) + arr.shape[1:])
            new[:n] = arr
            setattr(self, name, new)
        c = self.config
        top = 1.0 / (1.0 - c.gamma * c.lam) if c.gamma * c.lam < 1 else 1e6
        for name in ("e_q", "e_Q"):  # traces lie in [0, 1 / (1 - gamma lambda)]
            e = getattr(self, name)
            if e.min(initial=0.0) < 0 or e.max(initial=0.0) > top * (1 + 1e-9):
                raise ValueError(f"sarsa-lambda state {name!r} must lie in [0, {top:g}]")
        self.updates = int(counters[0])
        self._wcache = None
        if counters[1]:
            a = check_array("sarsa-lambda next_action", state["next_action"])
            a2 = self._check_action(int(a[0]) if self.action_grid is None else a.copy())
            s2 = check_array("sarsa-lambda next_state", state["next_state"], (self._scale.size,))
            self._next = (s2.copy(), a2)
        else:
            self._next = None
        if "agents" in state:
            self._set_agents_state(state, n, cap)
        else:
            self._agent, self._agents, self._clean = None, {}, not counters[1]
        self.rng = rng_from_state_array(state["rng"])
