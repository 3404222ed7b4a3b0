"""NavBrain: the agent-tick API a game loop drives, one call per bot per tick.

A game has no episodes. Each tick a bot asks ``action = brain.act(obs)`` and later reports
``brain.reward(r)``; learning happens inside these two calls, one transition per tick:

- the transition ``(s, a, r, s')`` of an agent completes when its next ``act`` arrives
  (the learner bootstraps from ``s'``), or at once with ``reward(r, terminal=True)``
  (no bootstrap);
- rewards reported between two acts are summed (like ML-Agents' ``AddReward``); an act
  with no reward since the previous one completes the transition with reward 0;
- ``reward(r, truncated=True)`` marks a break in continuity without a terminal state
  (respawn, teleport, time limit). The right target would bootstrap from the state just
  before the jump, which the brain only has if the game passes it as ``final_obs``; then
  the transition is learned with that bootstrap. Without ``final_obs`` the transition is
  dropped (counted in ``stats()["dropped"]``): learning it without bootstrap would teach
  that the state is terminal, and bootstrapping from the post-jump observation would
  link unrelated states. Terminal wins when both flags are set (as in Gymnasium).
- ``act(obs, explore=False)`` is a pure query: a greedy action, nothing recorded, nothing
  learned, no random draw. ``learn=True`` overrides that (a deployed bot that acts
  greedily and keeps adapting); ``learn=False`` with ``explore=True`` draws an
  exploratory action without recording it.

Many bots share one brain: every call takes ``agent_id`` (an int or a str; default 0) and
each agent keeps its own pending transition, and its own episode memory in a learner that
keeps one (eligibility traces: ``Learner.agent_memory``, see ``select_agent``).
``act_batch`` / ``reward_batch`` serve N bots in one call: ``act_batch`` first completes
every listed agent's pending transition (in the order given), then picks all N actions
from the updated learner.

Observations outside the observation box are clipped into it by default (games overshoot
their nominal bounds; the case base's range-normalized distances are only meaningful
inside the box), counted in ``stats()["clipped"]``; ``out_of_box="raise"`` refuses them.
NaN/inf, wrong shapes, bad rewards or flags, and rewards with no pending transition raise
a ``ValueError`` naming the value, before anything in the brain changes.

``save(path)`` writes one ``.npz`` (see ``navbot.persistence``; no pickle; a JSON header
with the format name and version, the spaces and the config; the learner's arrays, rng
included; the pending transitions), atomically. ``NavBrain.load(path)`` continues
bit-for-bit. Not thread-safe.

The first brain of a process starts a background kernel warm-up (``navbot.warmup``):
until the compiled kernels are ready, the learner runs the same kernels as plain Python
(bit-identical, slower), so no ``act`` waits for numba. ``warmup="now"`` blocks instead,
``"off"`` compiles on first use (default: ``$NAVBOT_WARMUP``, else ``"background"``);
``NavBrain.warmup()`` waits until the kernels are ready.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

import navbot.kernels as kernels
from navbot.checks import (
    _ID_MAX,
    _ID_MIN,
    REWARD_LIMIT,
    _check_agent_id,
    _check_flag,
    _check_reward,
    _check_sum,
    _inside_check,
    as_space,
)
from navbot.config import config_from_dict
from navbot.io import MAX_BYTES
from navbot.learners import LEARNERS, make_learner
from navbot.persistence import FORMAT, VERSION, load_brain, save_brain
from navbot.spaces import Box, Discrete, check_array, real_array

__all__ = ["BrainConfig", "NavBrain", "as_space", "FORMAT", "VERSION", "REWARD_LIMIT"]

_OUT_OF_BOX = ("clip", "raise")
_F64 = np.dtype(np.float64)


@dataclass
class BrainConfig:
    learner: str = "case-based"
    """registry name of the learner (a key of navbot.learners.LEARNERS)"""
    learner_config: dict = field(default_factory=dict)
    """the learner's own config: a dict of its config dataclass fields, or that dataclass"""
    out_of_box: str = "clip"
    """an observation outside the observation box is "clip"ped into it, or "raise"s"""
    preset: str | None = None
    """the learner's preset ("planning", "model-free", "paper"; case-based only); None: the
    learner config's own, else the measured default (DEFAULT_PRESET in
    navbot.learners.case_based) when learner_config is empty"""

    def __post_init__(self) -> None:
        if not isinstance(self.learner, str) or self.learner not in LEARNERS:
            raise ValueError(
                f"brain learner must be one of {sorted(LEARNERS)}, got {self.learner!r}"
            )
        if self.out_of_box not in _OUT_OF_BOX:
            raise ValueError(
                f"brain out_of_box must be one of {list(_OUT_OF_BOX)}, got {self.out_of_box!r}"
            )
        cfg = self.learner_config
        if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
            expected = LEARNERS[self.learner][1]
            if not isinstance(cfg, expected):
                raise ValueError(
                    f"brain learner_config for {self.learner!r} must be a {expected.__name__} "
                    f"or a dict, got a {type(cfg).__name__}"
                )
            self.learner_config = dataclasses.asdict(cfg)
        elif cfg is None:
            self.learner_config = {}
        elif isinstance(cfg, Mapping):
            self.learner_config = dict(cfg)
        else:
            raise ValueError(f"brain learner_config must be a dict or a dataclass, got {cfg!r}")
        presets = getattr(LEARNERS[self.learner][1], "PRESETS", None)
        if self.preset is not None and (presets is None or self.preset not in presets):
            raise ValueError(
                f"brain preset must be None or one of {sorted(presets or ())} for learner "
                f"{self.learner!r}, got {self.preset!r}"
            )


def _brain_config(config) -> BrainConfig:
    """Accept None, a BrainConfig, a dict of its fields, or a learner's config dataclass."""
    if config is None:
        return BrainConfig()
    if isinstance(config, BrainConfig):
        return dataclasses.replace(config, learner_config=dict(config.learner_config))
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        for name, (_, cfg_cls) in LEARNERS.items():
            if type(config) is cfg_cls:
                return BrainConfig(learner=name, learner_config=config)
        raise ValueError(f"brain config: {type(config).__name__} is no known learner config")
    if isinstance(config, Mapping):
        return config_from_dict(BrainConfig, config, where="brain config")
    raise ValueError(f"brain config must be None, a dict or a dataclass, got {config!r}")


class NavBrain:
    """A learner behind the per-tick calls of a game loop; see the module docstring."""

    def __init__(
        self,
        observation_space,
        action_space,
        config=None,
        seed: int = 0,
        warmup=None,
        preset=None,
    ):
        if warmup is None:  # $NAVBOT_WARMUP, else background (the test suite sets "now")
            warmup = os.environ.get("NAVBOT_WARMUP") or "background"
        if warmup not in ("background", "now", "off"):
            raise ValueError(f"warmup must be 'background', 'now' or 'off', got {warmup!r}")
        if warmup != "off":  # before the learner: its constructor may call a kernel
            kernels.warmup(NavBrain, background=warmup == "background")
        obs_space = as_space(observation_space, "observation_space")
        if not isinstance(obs_space, Box):
            raise ValueError(f"observation_space must be a box of reals, got {obs_space!r}")
        act_space = as_space(action_space, "action_space")
        if (
            isinstance(seed, bool)
            or not isinstance(seed, int | np.integer)
            or not 0 <= seed < 2**63
        ):
            raise ValueError(f"seed must be an integer in [0, 2**63), got {seed!r}")
        self.config = _brain_config(config)
        if preset is not None:
            self.config = dataclasses.replace(self.config, preset=preset)
        cfg_cls = LEARNERS[self.config.learner][1]
        if hasattr(cfg_cls, "with_default_preset"):
            self.config.learner_config = cfg_cls.with_default_preset(
                self.config.learner_config, self.config.preset
            )
        if self.config.learner == "case-based":
            # a game plays for ever: bound the case values unless told otherwise (the
            # learner's own default keeps the paper's unbounded update for the experiments)
            self.config.learner_config.setdefault("value_bound", True)
        self.observation_space = obs_space
        self.action_space = act_space
        self.seed = int(seed)
        self.learner = make_learner(
            self.config.learner, obs_space, act_space, self.config.learner_config, self.seed
        )
        # learn(s, a, r, s', False) + act(s') in one call, where the learner has it
        # (a learner may take NavBrain's checked copies as they are: _learn_act_owned)
        self._fused = getattr(self.learner, "_learn_act_owned", None) or getattr(
            self.learner, "learn_act", None
        )
        self._discrete = isinstance(act_space, Discrete)
        # trace learners: select the agent's memory before each learn/act/end_episode
        self._per_agent = bool(getattr(self.learner, "agent_memory", False))
        self._shape = obs_space.shape
        self._low, self._high = obs_space.low, obs_space.high
        self._lowl, self._highl = obs_space.low.tolist(), obs_space.high.tolist()
        self._inside = _inside_check(obs_space.low, obs_space.high)
        self._clip = self.config.out_of_box == "clip"
        # agent_id -> [state, action, summed reward, rewarded?]
        self._pending: dict[int | str, list] = {}
        self._counts = {
            "ticks": 0,
            "queries": 0,
            "transitions": 0,
            "terminals": 0,
            "truncations": 0,
            "dropped": 0,
            "clipped": 0,
        }

    # -- validation (no side effects except the clip counter, applied by callers) -----
    def _check_obs(self, obs, name: str = "observation") -> tuple[np.ndarray, bool]:
        """An owned float64 copy of ``obs`` inside the box, and whether it was clipped."""
        if obs.__class__ is np.ndarray and obs.dtype is _F64:
            x = obs.copy()  # the fast path; the caller may reuse its array
        else:
            x = np.array(real_array(name, obs), dtype=np.float64)
        if x.shape != self._shape:
            raise ValueError(f"{name} must have shape {self._shape}, got shape {x.shape}")
        if self._inside(x):
            return x, False
        return self._out_of_box(name, x[None])[0][0], True

    def _check_obs_batch(self, obs, name: str = "observations") -> tuple[np.ndarray, int]:
        X = np.array(real_array(name, obs), dtype=np.float64)
        if X.ndim != 2 or X.shape[1:] != self._shape:
            raise ValueError(f"{name} must have shape (n, {self._shape[0]}), got {X.shape}")
        inside = np.all((X >= self._low) & (X <= self._high), axis=1)
        if bool(np.all(inside)):
            return X, 0
        return self._out_of_box(name, X)

    def _out_of_box(self, name: str, X: np.ndarray) -> tuple[np.ndarray, int]:
        bad = ~np.all(np.isfinite(X), axis=1)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ValueError(f"{name} must be finite (no NaN or inf), got {X[i].tolist()}")
        outside = ~np.all((X >= self._low) & (X <= self._high), axis=1)
        if not self._clip:
            i = int(np.argmax(outside))
            raise ValueError(
                f"{name} {X[i].tolist()} lies outside the observation box "
                f"{self._lowl} .. {self._highl} (out_of_box='raise')"
            )
        return np.clip(X, self._low, self._high), int(np.sum(outside))

    def _check_ids(self, agent_ids, n: int) -> list:
        if agent_ids is None:
            return list(range(n))
        if (
            isinstance(agent_ids, str)
            or not isinstance(agent_ids, Sequence | np.ndarray)
            or np.ndim(agent_ids) != 1
        ):
            raise ValueError(f"agent_ids must be a sequence of {n} ids, got {agent_ids!r}")
        ids = [_check_agent_id(a) for a in agent_ids]
        if len(ids) != n:
            raise ValueError(f"agent_ids has {len(ids)} ids for {n} observations/rewards")
        if len(set(ids)) != n:
            dup = sorted({str(a) for a in ids if ids.count(a) > 1})
            raise ValueError(f"agent_ids must be unique within one batch; repeated: {dup}")
        return ids

    # -- the tick ---------------------------------------------------------------------
    def act(self, obs, explore: bool = True, agent_id: int | str = 0, learn: bool | None = None):
        """The action for ``obs``; completes and learns this agent's pending transition.

        ``explore=False`` alone is a pure greedy query (``learn`` defaults to ``explore``).
        Returns an ``int`` (discrete actions) or a float array of shape ``(k,)``.
        """
        s, clipped = self._check_obs(obs)
        if agent_id.__class__ is not int or not _ID_MIN <= agent_id <= _ID_MAX:
            agent_id = _check_agent_id(agent_id)
        if explore is not True and explore is not False:
            explore = _check_flag("explore", explore)
        learn = explore if learn is None else _check_flag("learn", learn)
        counts = self._counts
        if clipped:
            counts["clipped"] += 1
        learner = self.learner
        if self._per_agent:
            learner.select_agent(agent_id)
        if not learn:
            counts["queries"] += 1
            a = learner.act(s, explore)
            return a if self._discrete else np.array(a, dtype=np.float64)
        p = self._pending.get(agent_id)
        if p is None:
            a = learner.act(s, explore)
        elif self._fused is not None:
            a = self._fused(p[0], p[1], p[2], s, explore)  # one case-base query at s
            counts["transitions"] += 1
        else:
            learner.learn(p[0], p[1], p[2], s, False)
            counts["transitions"] += 1
            a = learner.act(s, explore)
        if p is None:
            self._pending[agent_id] = [s, a, 0.0, False]
        else:
            p[0], p[1], p[2], p[3] = s, a, 0.0, False
        counts["ticks"] += 1
        return a if self._discrete else np.array(a, dtype=np.float64)

    def reward(
        self,
        r: float,
        terminal: bool = False,
        truncated: bool = False,
        agent_id: int | str = 0,
        final_obs=None,
    ) -> None:
        """Report reward ``r`` for this agent's last action (see the module docstring).

        ``final_obs``, only with ``truncated=True``: the state reached just before the
        jump; the transition then bootstraps from it instead of being dropped.
        """
        if r.__class__ is not float or not math.isfinite(r):
            r = _check_reward(r)
        if terminal is not False:
            terminal = _check_flag("terminal", terminal)
        if truncated is not False:
            truncated = _check_flag("truncated", truncated)
        if agent_id.__class__ is not int or not _ID_MIN <= agent_id <= _ID_MAX:
            agent_id = _check_agent_id(agent_id)
        p = self._pending.get(agent_id)
        if p is None:
            raise ValueError(
                f"reward for agent {agent_id!r} before any act: there is no pending "
                "transition (the last one ended, or act was a pure query)"
            )
        total = p[2] + r
        if not -REWARD_LIMIT <= total <= REWARD_LIMIT:
            _check_sum(agent_id, total, r)
        final = None
        clipped = 0
        if final_obs is not None:
            if not truncated or terminal:
                raise ValueError("final_obs is only used with truncated=True (and not terminal)")
            final, clipped = self._check_obs(final_obs, "final_obs")
        if clipped:
            self._counts["clipped"] += 1
        if not (terminal or truncated):
            p[2] = total
            p[3] = True
            return
        self._end(agent_id, p, r, terminal, final)

    def _end(self, agent_id, p: list, r: float, terminal: bool, final) -> None:
        # learn first: should the learner raise, the pending transition is kept
        counts = self._counts
        if self._per_agent:
            self.learner.select_agent(agent_id)
        if terminal:
            # next_state is unused at a terminal transition; the state itself keeps shapes valid
            self.learner.learn(p[0], p[1], p[2] + r, p[0], True)
            counts["transitions"] += 1
            counts["terminals"] += 1
        else:
            if final is not None:
                self.learner.learn(p[0], p[1], p[2] + r, final, False)
                counts["transitions"] += 1
            counts["truncations"] += 1
            if final is None:
                counts["dropped"] += 1
        del self._pending[agent_id]
        self.learner.end_episode()  # this agent's only, in an agent_memory learner

    # -- many bots --------------------------------------------------------------------
    def act_batch(self, obs, agent_ids=None, explore: bool = True, learn: bool | None = None):
        """Actions for N bots, ``obs`` of shape ``(n, d)``; ``agent_ids`` defaults to 0..n-1.

        Completes each listed agent's pending transition (in order), then picks every
        action from the updated learner. Returns ``(n,)`` int64 or ``(n, k)`` float64.
        """
        X, clipped = self._check_obs_batch(obs)
        ids = self._check_ids(agent_ids, len(X))
        explore = _check_flag("explore", explore)
        learn = explore if learn is None else _check_flag("learn", learn)
        counts = self._counts
        counts["clipped"] += clipped
        learner = self.learner
        if learn:
            pending, learn_one, done = self._pending, learner.learn, 0
            for agent_id, s2 in zip(ids, X):
                p = pending.get(agent_id)
                if p is not None:
                    if self._per_agent:
                        learner.select_agent(agent_id)
                    learn_one(p[0], p[1], p[2], s2, False)
                    done += 1
            counts["transitions"] += done
        if not explore:
            A = np.asarray(learner.greedy_actions(X))
        elif self._per_agent:  # each agent's pending on-policy action lives in its memory
            A = []
            for agent_id, x in zip(ids, X):
                learner.select_agent(agent_id)
                A.append(learner.act(x, True))
            A = np.array(A)
        else:
            A = np.asarray(learner.act_batch(X, explore=True))
        if self._discrete:
            A = A.astype(np.int64).reshape(len(X))
        else:
            A = A.astype(np.float64).reshape(len(X), self.action_space.dim)
        if not learn:
            counts["queries"] += len(X)
            return A
        pending = self._pending
        acts = A.tolist() if self._discrete else list(A.copy())
        for agent_id, s, a in zip(ids, X, acts):
            pending[agent_id] = [s, a, 0.0, False]
        counts["ticks"] += len(X)
        return A

    def reward_batch(
        self, rewards, terminal=False, truncated=False, agent_ids=None, final_obs=None
    ) -> None:
        """Rewards for N bots; ``terminal``/``truncated`` are bools or ``(n,)`` bool arrays.

        ``final_obs`` ``(n, d)``: rows of truncated (non-terminal) agents are used as their
        pre-jump states (see ``reward``); the other rows are ignored.
        """
        R = check_array("rewards", rewards)
        if R.ndim != 1:
            raise ValueError(f"rewards must have shape (n,), got {R.shape}")
        n = len(R)
        ids = self._check_ids(agent_ids, n)
        term = self._flags("terminal", terminal, n)
        trunc = self._flags("truncated", truncated, n)
        missing = [a for a in ids if a not in self._pending]
        if missing:
            raise ValueError(f"reward for agent(s) {missing} before any act: no pending transition")
        totals = np.array([self._pending[a][2] for a in ids], dtype=np.float64) + R
        over = ~(np.abs(totals) <= REWARD_LIMIT)
        if np.any(over):
            i = int(np.argmax(over))
            _check_sum(ids[i], float(totals[i]), float(R[i]))
        F = None
        clipped = 0
        if final_obs is not None:
            use = trunc & ~term
            F = np.array(real_array("final_obs", final_obs), dtype=np.float64)
            if F.shape != (n, *self._shape):
                raise ValueError(f"final_obs must have shape {(n, *self._shape)}, got {F.shape}")
            if np.any(use):
                F[use], clipped = self._check_obs_batch(F[use], "final_obs")
        self._counts["clipped"] += clipped
        pending, rs, ends = self._pending, R.tolist(), (term | trunc).tolist()
        for i, agent_id in enumerate(ids):
            p = pending[agent_id]
            if ends[i]:
                final = F[i] if F is not None and trunc[i] and not term[i] else None
                self._end(agent_id, p, rs[i], bool(term[i]), final)
            else:
                p[2] = float(totals[i])
                p[3] = True

    @staticmethod
    def _flags(name: str, value, n: int) -> np.ndarray:
        if value is True or value is False or isinstance(value, np.bool_):
            return np.full(n, bool(value))
        arr = np.asarray(value)
        if arr.dtype != np.bool_ or arr.shape != (n,):
            raise ValueError(
                f"{name} must be a bool or a bool array of shape ({n},), got {value!r}"
            )
        return arr

    # -- idle time ----------------------------------------------------------------------
    def plan(self, max_updates: int | None = None, max_seconds: float | None = None) -> int:
        """Spend idle frame time on planning (replays of remembered transitions).

        Stops after ``max_updates`` replays or ``max_seconds`` of wall-clock time, whichever
        comes first. Only ``max_updates`` is deterministic (``max_seconds`` depends on the
        machine). Returns the replays done; 0 for a learner that does not plan.
        """
        if isinstance(max_updates, int | np.integer) and max_updates > 2**31:
            raise ValueError(f"max_updates must be at most 2**31 per call, got {max_updates!r}")
        return int(self.learner.plan(max_updates=max_updates, max_seconds=max_seconds))

    # -- readability ------------------------------------------------------------------
    def explain(self, obs) -> dict:
        """The active cases at ``obs``, their weights, and the Q-value of each action.

        Keys (case-based learner): ``case_ids``, ``centres``, ``weights``, ``action_grid``,
        ``q_cases``, ``q``, ``best_action``; plus ``observation`` (after clipping) and
        ``learner``. Changes nothing.
        """
        s, _ = self._check_obs(obs)
        out = dict(self.learner.explain(s))
        out["observation"] = s
        out["learner"] = self.learner.name
        return out

    def stats(self) -> dict:
        """Case count and memory of the learner, and the brain's tick counters."""
        ls = self.learner.stats()
        return {
            "learner": self.learner.name,
            "cases": int(ls.get("items", 0)),
            "bytes": int(ls.get("bytes", 0)),
            "updates": int(ls.get("updates", self._counts["transitions"])),
            **self._counts,
            "pending": len(self._pending),
            "learner_stats": ls,
        }

    def __repr__(self) -> str:
        st = self.learner.stats()
        return (
            f"NavBrain({self.learner.name}, {int(st.get('items', 0))} cases, "
            f"{self._counts['ticks']} ticks, {len(self._pending)} pending)"
        )

    def pending_agents(self) -> list:
        """The agents whose last action still awaits its transition."""
        return list(self._pending)

    @staticmethod
    def warmup(background: bool = False, verbose: bool = False) -> dict:
        """Compile (or load from the cache) the learners' kernels now; once per process.

        Waits for a warm-up already running in the background (``NavBrain(...)`` starts
        one unless ``warmup="off"``). See ``navbot.warmup``. Returns its status.
        """
        kernels.warmup(NavBrain, background=background, verbose=verbose)
        if not background:
            kernels.wait_warmup()
        return kernels.status()

    # -- persistence (navbot.persistence) ------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the whole brain to ``path`` (.npz, no pickle), atomically."""
        save_brain(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike, max_bytes: int = MAX_BYTES) -> NavBrain:
        """Read a brain written by ``save``; a corrupt or foreign file raises ValueError.

        A missing file raises the usual OSError. Nothing in the file is executed.
        """
        return load_brain(cls, path, max_bytes)
