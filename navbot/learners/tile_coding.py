"""Tile-coding Sarsa(lambda): the classical linear baseline on Mountain-Car.

Binary features from tile coding (Sutton & Barto, 2nd ed., section 12.7 and Example 10.1):
``tilings`` overlapping grids of ``tiles`` x ... x ``tiles`` tiles cover the observation
box. Tiling ``t`` is shifted by ``t * displacement / tilings`` of a tile (taken modulo one
tile), with ``displacement`` the first odd integers (1, 3, 5, ...) by default, the
asymmetric offsets S&B recommend; each tiling has ``tiles + 1`` tiles per dimension so
that every shift still covers the whole box. A state activates exactly one tile per
tiling, and

    Q(s, a) = sum_t w[a, tile_t(s)]

with one weight vector per action. Learning is Sarsa(lambda) (S&B section 12.7):

    delta = r + gamma * Q(s', a') - Q(s, a)      (no bootstrap at a terminal transition)
    z <- gamma lambda z;  z[a, tile_t(s)] += 1   ("accumulating") or = 1 ("replacing")
    w <- w + alpha / tilings * delta * z

where ``a'`` is the behaviour policy's action at ``s'``, drawn in ``learn`` and returned
by the next ``act(s')`` (on-policy). The behaviour is epsilon-greedy with ties broken at
random; with the zero initialization and -1 rewards the values are optimistic, which is
the exploration S&B use (epsilon 0). The greedy policy (evaluation, ``explore=False``)
takes the first best action and draws nothing.

Traces belong to an episode of one agent. Behind NavBrain each agent has its own trace and
its own pending ``a'`` (``agent_memory = True``; NavBrain calls ``select_agent`` before
an agent's ``learn``/``act`` and ``end_episode`` at its terminal or truncation).

Choices where the textbook is open:

- Observations outside the box count as the nearest point of the box (tile indices are
  clipped).
- Random draws (epsilon, ties) come from a splitmix64 generator held in the learner's
  state (seeded from the run seed), so the numba kernels draw without calling back into
  Python and a restored learner continues bit for bit.
- Box action spaces act on a grid of ``action_bins`` values per dimension, like the
  tabular baseline; a given action is learned as the nearest grid action.
- No hashing: the weights are dense, ``tilings * (tiles + 1)^d`` per action, which is
  refused above ``MAX_FEATURES`` (use fewer tiles for high-dimensional states).
- gamma = 1 is the Mountain-Car setting (every episode ends); a game without terminal
  states needs gamma < 1.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass

import numpy as np

from navbot.config import check, setting
from navbot.learners.base import Learner
from navbot.learners.tile_coding_kernels import _act_fast, _learn_fast, _q_batch, _tiles
from navbot.spaces import Box, Discrete, check_array

__all__ = ["TileCodingConfig", "TileCodingSarsa"]

TRACE_KINDS = ("accumulating", "replacing")
ANCHORS = ("low", "zero")
#: refuse weight vectors longer than this per action (8 bytes each, twice with traces)
MAX_FEATURES = 4_000_000


@dataclass
class TileCodingConfig:
    tilings: int = setting(8, lo=1)
    """number of overlapping tilings (binary features active per state)"""
    tiles: int = setting(8, lo=1)
    """tiles per state dimension in each tiling, spanning the observation box"""
    displacement: list[int] = setting(default_factory=list, lo=1)
    """per-dimension shift of successive tilings, in tile/tilings units (empty: 1, 3, 5, ...)"""
    anchor: str = setting("low", choices=ANCHORS)
    """where tiling 0's tile edges sit: 'low' (the box's low corner) or 'zero' (the origin, as
    S&B's tiles3 code: floor(s * tiles / span + shift))"""
    alpha: float = setting(0.2, lo=0.0, lo_open=True, hi=1.0)
    """step size, shared by the tilings: each active weight moves by alpha/tilings * delta"""
    gamma: float = setting(1.0, lo=0.0, hi=1.0)
    """discount factor (1 for episodic Mountain-Car)"""
    lam: float = setting(0.9, lo=0.0, hi=1.0)
    """trace decay lambda"""
    traces: str = setting("accumulating", choices=TRACE_KINDS)
    """'accumulating' (z += 1 at active tiles) or 'replacing' (z = 1 at active tiles)"""
    epsilon: float = setting(0.0, lo=0.0, hi=1.0)
    """probability of a uniform random action while exploring (0: optimism explores)"""
    q_init: float = 0.0
    """initial Q of every state and action (0 is optimistic under -1 rewards)"""
    action_bins: int = setting(3, lo=2)
    """grid actions per dimension when the action space is a Box"""

    def __post_init__(self) -> None:
        check(self, "tile-coding")  # types and the bounds above
        self.displacement = list(self.displacement)


class _Memory:
    """One agent's episode memory: its trace and its pending on-policy (s', a')."""

    __slots__ = ("z", "live", "nxt", "mem")

    def __init__(self, shape: tuple[int, int], d: int):
        self.z = np.zeros(shape)
        self.live = np.zeros(shape[0] * shape[1], dtype=np.int64)
        self.nxt = np.zeros(d)
        self.mem = np.zeros(3, dtype=np.int64)  # a' pending, that a', live trace count

    def clear(self) -> None:
        self.z.reshape(-1)[self.live[: self.mem[2]]] = 0.0
        self.mem[:] = 0

    @property
    def idle(self) -> bool:
        return self.mem[0] == 0 and self.mem[2] == 0


class TileCodingSarsa(Learner):
    """Sarsa(lambda) over binary tile features; see the module docstring."""

    name = "tile-coding"
    agent_memory = True

    def __init__(self, observation_space: Box, action_space, config: TileCodingConfig, seed: int):
        super().__init__(observation_space, action_space, config, seed)
        c = config
        d = observation_space.dim
        disp = c.displacement or [2 * k + 1 for k in range(d)]
        if len(disp) != d:
            raise ValueError(
                f"tile-coding displacement has {len(disp)} entries, the state space {d} dimensions"
            )
        per_tiling = (c.tiles + 1) ** d
        self.n_features = c.tilings * per_tiling
        if self.n_features > MAX_FEATURES:
            raise ValueError(
                f"tile-coding with {c.tilings} tilings of {c.tiles}^{d} tiles makes "
                f"{self.n_features} features per action, over the {MAX_FEATURES} limit; lower "
                "tiles or tilings"
            )
        if isinstance(action_space, Discrete):
            self.action_grid = None
            self.n_actions = action_space.n
        else:
            axes = [
                np.linspace(lo, hi, c.action_bins)
                for lo, hi in zip(action_space.low, action_space.high)
            ]
            self.action_grid = np.array(list(itertools.product(*axes)))
            self.n_actions = len(self.action_grid)
        self._low = observation_space.low.copy()
        self._scale = 1.0 / observation_space.span
        t = np.arange(c.tilings)[:, None]
        shift = t * np.asarray(disp)[None, :] / c.tilings
        if c.anchor == "zero":  # edges at multiples of a tile from the origin, not from low
            shift = shift + self._low * c.tiles * self._scale
        self._offsets = np.ascontiguousarray(shift % 1.0)
        self._strides = np.array([(c.tiles + 1) ** k for k in range(d + 1)], dtype=np.int64)
        shape = (self.n_actions, self.n_features)
        self.w = np.full(shape, float(c.q_init) / c.tilings)
        self._par = np.array(
            [c.alpha / c.tilings, c.gamma, c.lam, c.epsilon, float(c.traces == "replacing")]
        )
        self._rs = np.array([self.rng.integers(0, 2**63)], dtype=np.uint64)
        self._feats = np.zeros((2, c.tilings), dtype=np.int64)
        self._q = np.zeros(self.n_actions)
        self._dshape = (d,)
        self._mem = _Memory(shape, d)
        self._agent: int | str = 0
        self._others: dict[int | str, _Memory] = {}
        self._spare: _Memory | None = None
        self.updates = 0

    # -- agents -----------------------------------------------------------------------
    def select_agent(self, agent_id: int | str) -> None:
        """Make ``agent_id``'s trace and pending a' current (NavBrain, many agents)."""
        if agent_id == self._agent and type(agent_id) is type(self._agent):
            return
        cur = self._mem
        if cur.idle:
            self._spare = cur  # idle memories are not kept per agent: one spare is reused
        else:
            self._others[self._agent] = cur
        mem = self._others.pop(agent_id, None)
        if mem is None:
            if self._spare is not None:
                mem, self._spare = self._spare, None
            else:
                mem = _Memory(self.w.shape, self._dshape[0])
        self._mem, self._agent = mem, agent_id

    def end_episode(self) -> None:
        """The current agent's episode ended: clear its trace and pending a'."""
        self._mem.clear()

    # -- validation -------------------------------------------------------------------
    def _vec(self, name: str, x) -> np.ndarray:
        if (
            type(x) is np.ndarray
            and x.dtype == np.float64
            and x.shape == self._dshape
            and x.flags.c_contiguous
            and x.flags.writeable
        ):
            return x  # finiteness is checked in the kernels, which need writeable C arrays
        return np.array(check_array(name, x, self._dshape), dtype=np.float64, order="C")

    def _action_index(self, action) -> int:
        if self.action_grid is None:
            if type(action) is int and 0 <= action < self.n_actions:
                return action
            return self.action_space.check("action", action)
        a = check_array("action", np.reshape(action, -1), self.action_space.shape)
        return int(np.argmin(((self.action_grid - a) ** 2).sum(axis=1)))

    def _action(self, j: int):
        return j if self.action_grid is None else self.action_grid[j].copy()

    # -- the interface ----------------------------------------------------------------
    def act(self, state, explore: bool = True):
        s = self._vec("state", state)
        m = self._mem
        if explore and m.mem[0] and s.tolist() == m.nxt.tolist():
            return self._action(int(m.mem[1]))  # the on-policy a' drawn by learn
        j = _act_fast(
            self.w, s, self._low, self._scale, self._offsets, self._strides, self.config.tiles,
            m.nxt, m.mem, bool(explore), self._par[3], self._rs, self._feats, self._q,
        )  # fmt: skip
        if j < 0:
            raise ValueError(f"state must be finite, got {s.tolist()}")
        return self._action(j)

    def learn(self, state, action, reward, next_state, terminal) -> float:
        s = self._vec("state", state)
        s2 = self._vec("next_state", next_state)
        j = self._action_index(action)
        if type(reward) is not float:
            reward = float(check_array("reward", reward, ()))
        elif not math.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward!r}")
        m = self._mem
        delta, code = _learn_fast(
            self.w, m.z, m.live, s, j, reward, s2, bool(terminal), self._low, self._scale,
            self._offsets, self._strides, self.config.tiles, self._par, m.nxt, m.mem, self._rs,
            self._feats, self._q,
        )  # fmt: skip
        if code == 1:
            raise ValueError(f"state must be finite, got {s.tolist()}")
        if code == 2:
            raise ValueError(f"next_state must be finite, got {s2.tolist()}")
        self.updates += 1
        return delta

    def learn_act(self, state, action, reward, next_state, explore: bool = True):
        """``learn(state, action, reward, next_state, False)`` then ``act(next_state,
        explore)`` (NavBrain's fused tick): exploring, the action is the a' that learn drew.
        """
        self.learn(state, action, reward, next_state, False)
        if explore:
            return self._action(int(self._mem.mem[1]))
        return self.act(next_state, False)

    def q_values(self, states) -> np.ndarray:
        S = self.observation_space.check_batch("states", states)
        S = np.ascontiguousarray(S)
        out = np.empty((len(S), self.n_actions))
        _q_batch(
            self.w, S, self._low, self._scale, self._offsets, self._strides, self.config.tiles,
            out,
        )  # fmt: skip
        return out

    def greedy_actions(self, states) -> np.ndarray:
        best = np.argmax(self.q_values(states), axis=1)
        return best.astype(np.int64) if self.action_grid is None else self.action_grid[best]

    def active_tiles(self, state) -> np.ndarray:
        """The index of the active tile of each tiling at ``state``, shape (tilings,)."""
        s = self._vec("state", state)
        out = np.zeros(self.config.tilings, dtype=np.int64)
        if not _tiles(
            s, self._low, self._scale, self._offsets, self._strides, self.config.tiles, out
        ):
            raise ValueError(f"state must be finite, got {s.tolist()}")
        return out

    def explain(self, state) -> dict:
        """The active tiles at ``state`` in NavBrain's ``explain`` form (tiles as cases).

        ``case_ids`` (tilings,) are the active tiles' feature indices, ``centres`` their
        centres in observation units (edge tiles may reach past the box), ``weights`` 1 /
        tilings each, ``q_cases`` (tilings, N) = tilings * w[:, tile], so that ``q`` =
        ``weights @ q_cases``; plus ``action_grid`` and ``best_action`` (greedy).
        """
        s = self._vec("state", state)
        ids = self.active_tiles(s)
        c = self.config
        d = self._dshape[0]
        local = ids - np.arange(c.tilings) * self._strides[d]
        coords = (local[:, None] // self._strides[None, :d]) % (c.tiles + 1)
        u = (coords + 0.5 - self._offsets) / c.tiles
        box = self.observation_space
        q_cases = c.tilings * self.w[:, ids].T
        weights = np.full(c.tilings, 1.0 / c.tilings)
        q = self.w[:, ids].sum(axis=1)
        if self.action_grid is None:
            vals = self.action_space.values or range(self.n_actions)
            grid = np.asarray(vals, dtype=np.float64)[:, None]
        else:
            grid = self.action_grid.copy()
        return {
            "case_ids": ids,
            "centres": box.low + u * box.span,
            "weights": weights,
            "action_grid": grid,
            "q_cases": q_cases,
            "q": q,
            "best_action": self._action(int(np.argmax(q))),
        }

    def stats(self) -> dict:
        agents = 1 + len(self._others)
        return {
            "items": int(self.n_features),
            "bytes": int(self.w.nbytes + agents * self._mem.z.nbytes),
            "updates": self.updates,
            "agents_with_traces": agents,
        }

    # -- persistence ------------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        ids = [self._agent, *self._others]
        mems = [self._mem, *self._others.values()]
        return {
            "w": self.w.copy(),
            "agent_ids": np.frombuffer(json.dumps(ids).encode(), dtype=np.uint8).copy(),
            "z": np.array([m.z for m in mems]),
            "next_state": np.array([m.nxt for m in mems]),
            "next_action": np.array([m.mem[:2] for m in mems], dtype=np.int64),
            "rng": self._rs.copy(),
            "updates": np.array(self.updates, dtype=np.int64),
        }

    def set_state(self, state) -> None:
        keys = {"w", "agent_ids", "z", "next_state", "next_action", "rng", "updates"}
        missing = sorted(keys - set(state))
        if missing:
            raise ValueError(f"tile-coding state lacks key(s) {missing}")
        try:
            ids = json.loads(bytes(np.asarray(state["agent_ids"], dtype=np.uint8)).decode())
        except (TypeError, ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"tile-coding state agent_ids is not a JSON list ({exc})") from None
        if (
            not isinstance(ids, list)
            or not ids
            or any(isinstance(i, bool) or not isinstance(i, int | str) for i in ids)
            or len({json.dumps(i) for i in ids}) != len(ids)
        ):
            raise ValueError(f"tile-coding state agent_ids must be unique ints/strs, got {ids!r}")
        m, d = len(ids), self._dshape[0]
        shapes = {
            "w": (np.float64, self.w.shape),
            "z": (np.float64, (m, *self.w.shape)),
            "next_state": (np.float64, (m, d)),
            "next_action": (np.int64, (m, 2)),
            "rng": (np.uint64, (1,)),
            "updates": (np.int64, ()),
        }
        for k, (dtype, shape) in shapes.items():
            arr = np.asarray(state[k])
            if arr.dtype != dtype or arr.shape != shape:
                raise ValueError(
                    f"tile-coding state {k!r} is {arr.dtype}{list(arr.shape)}, expected "
                    f"{np.dtype(dtype)}{list(shape)}"
                )
        for k in ("w", "z", "next_state"):
            if not np.all(np.isfinite(state[k])):
                raise ValueError(f"tile-coding state {k!r} holds NaN or inf")
        nxt_a = np.asarray(state["next_action"])
        if np.any((nxt_a[:, 0] != 0) & (nxt_a[:, 0] != 1)) or np.any(
            (nxt_a[:, 1] < 0) | (nxt_a[:, 1] >= self.n_actions)
        ):
            raise ValueError("tile-coding state next_action holds an invalid pending action")
        mems = []
        for i in range(m):
            mem = _Memory(self.w.shape, d)
            mem.z[:] = state["z"][i]
            mem.nxt[:] = state["next_state"][i]
            live = np.flatnonzero(mem.z)  # the order of the live list changes no arithmetic
            mem.live[: len(live)] = live
            mem.mem[:] = (nxt_a[i, 0], nxt_a[i, 1], len(live))
            mems.append(mem)
        self.w = np.array(state["w"], dtype=np.float64)
        self._agent, self._mem = ids[0], mems[0]
        self._others = dict(zip(ids[1:], mems[1:]))
        self._spare = None
        self._rs = np.array(state["rng"], dtype=np.uint64)
        self.updates = int(state["updates"])
