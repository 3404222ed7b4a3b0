"""NavBrain on any Gymnasium environment: spaces, actions, training and greedy evaluation.

:class:`GymBrain` builds a :class:`navbot.brain.NavBrain` from Gymnasium spaces and
translates on the way in and out (float32 observations, ``Discrete(n, start)``, float32
``Box`` actions)::

    env = gymnasium.make("MountainCar-v0")
    brain = GymBrain.for_env(env, seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(50_000):
        obs, r, term, trunc, _ = env.step(brain.act(obs))
        brain.reward(r, terminal=term, truncated=trunc, next_obs=obs)
        if term or trunc:
            obs, _ = env.reset()

Supported spaces: a bounded 1-D ``Box`` observation of at most ``MAX_OBS_DIM`` dimensions;
a ``Discrete`` or 1-D bounded ``Box`` action. Anything else raises a ValueError that says
what would work.

Unbounded observations (CartPole's velocities: ``inf`` or float32-max bounds). The case
base measures distances in range-normalized units, so it needs a finite, meaningful range
in every dimension. navbot's strategy: **the user supplies the bounds** (``obs_bounds``;
``None``/NaN entries keep the env's own finite bounds), and a missing bound is an error
that says so. ``obs_bounds="auto"`` (with :meth:`GymBrain.for_env`) fills them by a seeded
random-policy probe (:func:`estimate_bounds`: observed range plus a margin). Observations
outside the bounds are clipped into them (counted in ``stats()["clipped"]``): the cases
stay where they are and the brain keeps working; only resolution at the edges is lost.
Bounds are not re-estimated online, because moving them would move every stored case.

Truncation (time limits). Gymnasium gives the true next observation at a truncation, and
the right target bootstraps from it (a time limit is not part of the task's state).
NavBrain's ``reward(r, truncated=True)`` drops the pending transition unless it gets the
pre-jump state as ``final_obs``; :meth:`GymBrain.reward` passes ``next_obs`` on as
``final_obs``, so time-limited episodes still learn their last transition with bootstrap.
Terminal transitions never bootstrap.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from navbot.checks import _inside_check
from navbot.spaces import Box, Discrete

__all__ = [
    "GymBrain",
    "GymRun",
    "MAX_OBS_DIM",
    "PRESETS",
    "default_config",
    "estimate_bounds",
    "evaluate_returns",
    "navbot_spaces",
    "train_gym",
]

#: the largest observation a case base is asked to cover (cost and data needs grow with it)
MAX_OBS_DIM = 16
#: a bound this large is treated as "no bound" (CartPole uses float32-max for its velocities)
UNBOUNDED = 1e6


#: per-env case-based learner configs (others get the learner's defaults). On
#: MountainCar-v0 the defaults already explore: Q = 0 where no case is active is optimistic
#: under -1 rewards. MountainCarContinuous-v0 pays -0.1 a^2 per step and +100 at the goal,
#: so Q = 0 is pessimistic and the car learns to sit still; optimistic constant values
#: (100, the goal reward) for new cases and empty regions make it explore.
PRESETS: dict[str, dict] = {
    "MountainCarContinuous-v0": {"init": "constant", "q_init": 100.0, "q_default": 100.0},
}


def default_config(env_id: str) -> dict:
    """The NavBrain config ``navbot gym`` starts from: the case-based learner (tabular if
    it is absent) with the env's preset from ``PRESETS``, if any."""
    from navbot.learners import LEARNERS

    learner = "case-based" if "case-based" in LEARNERS else "tabular"
    preset = PRESETS.get(env_id, {}) if learner == "case-based" else {}
    return {"learner": learner, "learner_config": dict(preset)}


def _gym_spaces():
    try:
        from gymnasium import spaces
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "navbot.gym_brain needs Gymnasium: install the extra with `pip install navbot[gym]`"
        ) from exc
    return spaces


def _parse_bounds(obs_bounds, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` user bounds as float64 arrays; NaN where the user gave none."""
    if isinstance(obs_bounds, dict):
        unknown = sorted(set(obs_bounds) - {"low", "high"})
        if unknown:
            raise ValueError(f"obs_bounds: unknown key(s) {unknown}; expected 'low' and 'high'")
        pair = (obs_bounds.get("low"), obs_bounds.get("high"))
    else:
        try:
            pair = tuple(obs_bounds)
        except TypeError:
            raise ValueError(
                f"obs_bounds must be (low, high) or {{'low': ..., 'high': ...}}, got {obs_bounds!r}"
            ) from None
        if len(pair) != 2:
            raise ValueError(f"obs_bounds must be (low, high), got {len(pair)} items")
    out = []
    for name, part in zip(("low", "high"), pair):
        if part is None:
            out.append(np.full(dim, np.nan))
            continue
        vals = [np.nan if v is None else v for v in np.atleast_1d(np.asarray(part, dtype=object))]
        try:
            arr = np.asarray(vals, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"obs_bounds {name} must be numbers (or null), got {part!r}") from None
        if arr.shape != (dim,):
            raise ValueError(f"obs_bounds {name} must have {dim} entries, got {arr.shape[0]}")
        if np.any(np.isinf(arr)):
            raise ValueError(f"obs_bounds {name} must be finite, got {arr.tolist()}")
        out.append(arr)
    return out[0], out[1]


def _describe(space) -> str:
    return f"{type(space).__name__}{getattr(space, 'shape', '')}"


def navbot_spaces(observation_space, action_space, obs_bounds=None) -> tuple[Box, Box | Discrete]:
    """navbot ``Box``/``Discrete`` spaces for a pair of Gymnasium spaces (or a clear error)."""
    spaces = _gym_spaces()
    # -- observations -------------------------------------------------------------------
    ob = observation_space
    if isinstance(ob, spaces.Dict | spaces.Tuple):
        raise ValueError(
            f"{type(ob).__name__} observations are not supported: NavBrain needs one small "
            "bounded Box vector; wrap the env in gymnasium.wrappers.FlattenObservation (or pick "
            "the few fields that matter) so the observation is a 1-D Box"
        )
    if isinstance(ob, spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary):
        raise ValueError(
            f"{type(ob).__name__} observations are not supported: the case base interpolates "
            "between nearby continuous states; use the 'tabular' learner on a finite state "
            "set, or give NavBrain a 1-D Box of features"
        )
    if not isinstance(ob, spaces.Box):
        raise ValueError(f"unsupported observation space {ob!r}: NavBrain needs a 1-D Box")
    if len(ob.shape) != 1 or np.issubdtype(ob.dtype, np.integer):
        kind = "image" if len(ob.shape) >= 2 or ob.dtype == np.uint8 else "integer"
        raise ValueError(
            f"{kind} Box observations {ob.shape} {ob.dtype} are not supported: NavBrain needs a "
            f"1-D float Box of at most {MAX_OBS_DIM} features (positions, velocities, ranges); "
            "extract such features from the frame, or use a deep-RL library for pixels"
        )
    dim = int(ob.shape[0])
    if dim > MAX_OBS_DIM:
        raise ValueError(
            f"a {dim}-D observation is too large for a case base (at most {MAX_OBS_DIM}): "
            "select or project the features that matter first"
        )
    low = np.asarray(ob.low, dtype=np.float64).copy()
    high = np.asarray(ob.high, dtype=np.float64).copy()
    low[~(np.abs(low) < UNBOUNDED)] = np.nan
    high[~(np.abs(high) < UNBOUNDED)] = np.nan
    if obs_bounds is not None:
        ulow, uhigh = _parse_bounds(obs_bounds, dim)
        low = np.where(np.isnan(ulow), low, ulow)
        high = np.where(np.isnan(uhigh), high, uhigh)
    missing = np.flatnonzero(np.isnan(low) | np.isnan(high))
    if missing.size:
        raise ValueError(
            f"observation dimension(s) {missing.tolist()} of {_describe(ob)} are unbounded "
            f"(low {np.asarray(ob.low).tolist()}, high {np.asarray(ob.high).tolist()}): the "
            "case base needs a finite range in every dimension. Supply obs_bounds=(low, high) "
            "(null/NaN keeps the env's bound), or obs_bounds='auto' to estimate them with a "
            "random-policy probe (navbot gym ... --obs-bounds auto)"
        )
    if np.any(high <= low):
        raise ValueError(f"observation bounds need high > low, got {low.tolist()} .. {high}")
    obs_box = Box(low, high)
    # -- actions ------------------------------------------------------------------------
    ac = action_space
    if isinstance(ac, spaces.Discrete):
        return obs_box, Discrete(int(ac.n))
    if isinstance(ac, spaces.MultiDiscrete | spaces.MultiBinary):
        raise ValueError(
            f"{type(ac).__name__} actions are not supported: NavBrain picks one Discrete action "
            "or a 1-D Box action; wrap the env so its joint actions form one Discrete(n) "
            "(n = product of the choices)"
        )
    if isinstance(ac, spaces.Box):
        if len(ac.shape) != 1:
            raise ValueError(
                f"Box actions of shape {ac.shape} are not supported: NavBrain needs a 1-D Box "
                "action (reshape with a wrapper)"
            )
        alow = np.asarray(ac.low, dtype=np.float64)
        ahigh = np.asarray(ac.high, dtype=np.float64)
        if not (np.all(np.abs(alow) < UNBOUNDED) and np.all(np.abs(ahigh) < UNBOUNDED)):
            raise ValueError(
                f"unbounded Box actions {alow.tolist()} .. {ahigh.tolist()} are not supported: "
                "the case base discretizes a bounded action box; wrap the env with "
                "gymnasium.wrappers.RescaleAction or ClipAction to give it bounds"
            )
        return obs_box, Box(alow, ahigh)
    raise ValueError(
        f"unsupported action space {_describe(ac)}: NavBrain needs Discrete or a 1-D bounded Box"
    )


def estimate_bounds(env, steps: int = 5000, seed: int = 0, margin: float = 0.1):
    """Observation bounds from a seeded random-policy probe: observed range, widened by
    ``margin`` of the span on each side; the env's own finite bounds are kept where it has
    them. Returns ``(low, high)`` float64 arrays."""
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"probe steps must be an integer >= 1, got {steps!r}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"probe margin must be a finite number >= 0, got {margin!r}")
    env.action_space.seed(int(seed))
    obs, _ = env.reset(seed=int(seed))
    seen = [np.asarray(obs, dtype=np.float64)]
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        seen.append(np.asarray(obs, dtype=np.float64))
        if term or trunc:
            obs, _ = env.reset()
            seen.append(np.asarray(obs, dtype=np.float64))
    seen = np.asarray(seen).reshape(len(seen), -1)
    lo, hi = seen.min(axis=0), seen.max(axis=0)
    span = np.maximum(hi - lo, 1e-6)
    lo, hi = lo - margin * span, hi + margin * span
    env_lo = np.asarray(env.observation_space.low, dtype=np.float64).reshape(-1)
    env_hi = np.asarray(env.observation_space.high, dtype=np.float64).reshape(-1)
    # where the env has a real bound, it wins: the probe only fills the unbounded dimensions
    lo = np.where(np.abs(env_lo) < UNBOUNDED, env_lo, lo)
    hi = np.where(np.abs(env_hi) < UNBOUNDED, env_hi, hi)
    return lo, hi


class GymBrain:
    """A NavBrain with Gymnasium-shaped inputs and outputs (see the module docstring)."""

    def __init__(
        self,
        observation_space,
        action_space,
        config=None,
        seed: int = 0,
        obs_bounds=None,
    ):
        from navbot.brain import NavBrain

        self.gym_observation_space = observation_space
        self.gym_action_space = action_space
        self.observation_box, self.navbot_action_space = navbot_spaces(
            observation_space, action_space, obs_bounds
        )
        spaces = _gym_spaces()
        self._discrete = isinstance(action_space, spaces.Discrete)
        self._start = int(action_space.start) if self._discrete else 0
        self.brain = NavBrain(self.observation_box, self.navbot_action_space, config, seed)
        box = self.observation_box
        self._inside = _inside_check(box.low, box.high)
        self.clipped = 0

    @classmethod
    def for_env(cls, env, config=None, seed: int = 0, obs_bounds=None) -> GymBrain:
        """A brain for ``env``'s spaces; ``obs_bounds="auto"`` probes ``env`` for bounds.
        With ``config=None`` the env's preset applies (:func:`default_config`)."""
        spec = getattr(env, "spec", None)
        if config is None and spec is not None:
            config = default_config(spec.id)
        if isinstance(obs_bounds, str):
            if obs_bounds != "auto":
                raise ValueError(f"obs_bounds must be (low, high) or 'auto', got {obs_bounds!r}")
            obs_bounds = estimate_bounds(env, seed=seed)
        return cls(env.observation_space, env.action_space, config, seed, obs_bounds)

    # -- translation --------------------------------------------------------------------
    def observe(self, obs) -> np.ndarray:
        """The observation as the brain sees it: float64, clipped into the bounds."""
        box = self.observation_box
        arr = np.asarray(obs, dtype=np.float64).reshape(-1)
        if arr.shape != box.shape:
            raise ValueError(f"observation must have shape {box.shape}, got {np.shape(obs)}")
        if self._inside(arr):  # the tick's path (NaN is never inside)
            return arr
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"observation must be finite (no NaN or inf), got {arr.tolist()}")
        if np.any(arr < box.low) or np.any(arr > box.high):
            self.clipped += 1
            arr = np.clip(arr, box.low, box.high)
        return arr

    def to_gym_action(self, action):
        if self._discrete:
            return int(action) + self._start
        sp = self.gym_action_space
        a = np.asarray(action, dtype=np.float64).reshape(sp.shape)
        return np.clip(a, sp.low, sp.high).astype(sp.dtype)

    def to_gym_actions(self, actions) -> np.ndarray:
        if self._discrete:
            return np.asarray(actions, dtype=np.int64).reshape(-1) + self._start
        sp = self.gym_action_space
        a = np.asarray(actions, dtype=np.float64).reshape((-1, *sp.shape))
        return np.clip(a, sp.low, sp.high).astype(sp.dtype)

    # -- the tick API -------------------------------------------------------------------
    def act(self, obs, explore: bool = True):
        """The Gymnasium action for ``obs`` (exploratory and learning if ``explore``)."""
        return self.to_gym_action(self.brain.act(self.observe(obs), explore=explore))

    def reward(self, r, terminal: bool = False, truncated: bool = False, next_obs=None) -> None:
        """Reward the last action. At a truncation, ``next_obs`` (the env's final
        observation) lets the transition bootstrap from the true next state."""
        final = None
        if truncated and not terminal and next_obs is not None:
            final = self.observe(next_obs)
        self.brain.reward(
            float(r), terminal=bool(terminal), truncated=bool(truncated), final_obs=final
        )

    def greedy_batch(self, observations) -> np.ndarray:
        """Greedy Gymnasium actions for a batch of observations (a pure query: no learning)."""
        obs = np.asarray(observations, dtype=np.float64).reshape(len(observations), -1)
        obs = np.clip(obs, self.observation_box.low, self.observation_box.high)
        return self.to_gym_actions(self.brain.act_batch(obs, explore=False))

    def stats(self) -> dict:
        st = self.brain.stats()
        return {**st, "clipped": st.get("clipped", 0) + self.clipped}


# -- training and evaluation -------------------------------------------------------------
def evaluate_returns(
    make_env: Callable[[], object],
    policy: Callable[[np.ndarray], np.ndarray],
    episodes: int,
    seed: int,
    n_envs: int = 100,
    envs: list | None = None,
) -> np.ndarray:
    """Returns of ``episodes`` greedy episodes, episode ``i`` reset with seed ``seed + i``.

    Up to ``n_envs`` copies of the env run in lockstep so ``policy`` (a batch function
    ``obs (n, d) -> actions``) is called once per step for all of them.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"eval episodes must be an integer >= 1, got {episodes!r}")
    envs = envs if envs is not None else [make_env() for _ in range(min(episodes, n_envs))]
    returns = np.zeros(episodes)
    for first in range(0, episodes, len(envs)):
        batch = list(range(first, min(first + len(envs), episodes)))
        obs = [envs[k].reset(seed=int(seed) + i)[0] for k, i in enumerate(batch)]
        alive = list(range(len(batch)))
        while alive:
            actions = policy(np.asarray([obs[k] for k in alive]))
            still = []
            for k, a in zip(alive, actions):
                o, r, term, trunc, _ = envs[k].step(a)
                returns[batch[k]] += float(r)
                obs[k] = o
                if not (term or trunc):
                    still.append(k)
            alive = still
    return returns


CURVE_FIELDS = (
    "env_steps",
    "episodes",
    "mean_return",
    "std_return",
    "min_return",
    "max_return",
    "items",
)


@dataclass
class GymRun:
    """The result of :func:`train_gym`: the curve and its summary."""

    env_id: str
    seed: int
    curve: list[dict]
    """one row per evaluation, keys of ``CURVE_FIELDS``"""
    reward_threshold: float | None
    """the env spec's threshold (None if it has none)"""
    solved_at: int | None
    """env steps at the first evaluation whose mean return reached the threshold"""
    train_seconds: float = 0.0
    """wall time spent acting/learning/stepping the training env"""
    eval_seconds: float = 0.0
    """wall time spent in greedy evaluations"""
    cpu_seconds: float = 0.0
    """CPU time of the whole run (process time: on a shared machine, steadier than wall)"""
    stats: dict = field(default_factory=dict)
    """the brain's stats() at the end"""
    observation_box: dict = field(default_factory=dict)
    """the bounds the brain used (the env's, the user's or the probe's)"""
    geometry: list[dict] = field(default_factory=list)
    """per evaluation: env_steps, the case base's tau_s/delta_s/sigma_s and state_weights
    (case-based learner only; they change with the density controller)"""

    @property
    def stable_from(self) -> int | None:
        """Env steps from which every later evaluation stays at or above the threshold
        (None if the last one is below it); only meaningful when the run was not stopped."""
        if self.reward_threshold is None:
            return None
        t = None
        for row in reversed(self.curve):
            if row["mean_return"] < self.reward_threshold:
                break
            t = row["env_steps"]
        return t

    def tail(self) -> tuple[float, float | None]:
        """Mean greedy return over the evaluations of the second half of the run, and the
        fraction of them at or above the threshold (None without one)."""
        end = self.curve[-1]["env_steps"]
        rows = [r["mean_return"] for r in self.curve if r["env_steps"] >= end / 2] or [
            self.curve[-1]["mean_return"]
        ]
        frac = None
        if self.reward_threshold is not None:
            frac = float(np.mean([r >= self.reward_threshold for r in rows]))
        return float(np.mean(rows)), frac

    def summary(self) -> dict:
        last = self.curve[-1]
        tail_mean, tail_frac = self.tail()
        return {
            "env_id": self.env_id,
            "seed": self.seed,
            "env_steps": last["env_steps"],
            "episodes": last["episodes"],
            "final_mean_return": last["mean_return"],
            "best_mean_return": max(r["mean_return"] for r in self.curve),
            "reward_threshold": self.reward_threshold,
            "solved_at": self.solved_at,
            "stable_from": self.stable_from,
            "tail_mean_return": round(tail_mean, 3),
            "tail_solved_fraction": tail_frac,
            "train_seconds": round(self.train_seconds, 3),
            "eval_seconds": round(self.eval_seconds, 3),
            "cpu_seconds": round(self.cpu_seconds, 3),
            "stats": {k: v for k, v in self.stats.items() if isinstance(v, int | float | str)},
            "observation_box": self.observation_box,
        }


def _seeds(seed: int) -> tuple[int, int, int]:
    """Independent env, brain and evaluation seeds derived from one run seed."""
    a, b, c = np.random.SeedSequence([int(seed), 7]).generate_state(3)
    return int(a), int(b), int(c) % 2**30


def _threshold(env, threshold: float | None) -> float | None:
    if threshold is None:
        return env.spec.reward_threshold if env.spec is not None else None
    if isinstance(threshold, bool) or not np.isfinite(threshold):
        raise ValueError(f"threshold must be a finite number, got {threshold!r}")
    return threshold


def _bounds(gym, env_id: str, make_kwargs: dict, obs_bounds, env_seed: int):
    if not isinstance(obs_bounds, str):
        return obs_bounds
    if obs_bounds != "auto":
        raise ValueError(f"obs_bounds must be (low, high) or 'auto', got {obs_bounds!r}")
    probe = gym.make(env_id, **make_kwargs)
    bounds = estimate_bounds(probe, seed=env_seed)
    probe.close()
    return bounds


def train_gym(
    env_id: str,
    steps: int,
    seed: int = 0,
    eval_every: int = 5000,
    eval_episodes: int = 100,
    config=None,
    obs_bounds=None,
    stop_when_solved: bool = False,
    make_kwargs: dict | None = None,
    progress=None,
    threshold: float | None = None,
) -> GymRun:
    """Train a GymBrain on ``gymnasium.make(env_id)`` for ``steps`` env steps.

    The greedy policy is evaluated at step 0, every ``eval_every`` steps and at the end:
    the mean return over ``eval_episodes`` episodes with fixed seeds (the same episodes at
    every evaluation). Deterministic for a given seed (wall times aside). ``threshold``:
    the mean return that counts as solved (default: the env spec's ``reward_threshold``).
    """
    import gymnasium as gym

    try:
        import navbot.gym  # noqa: F401  (registers the navbot/... ids)
    except ImportError:  # pragma: no cover
        pass
    for name, v in (("steps", steps), ("eval_every", eval_every), ("eval_episodes", eval_episodes)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    make_kwargs = dict(make_kwargs or {})
    cpu0 = time.process_time()
    env_seed, brain_seed, eval_seed = _seeds(seed)
    try:
        env = gym.make(env_id, **make_kwargs)
    except gym.error.Error as exc:  # unknown id, missing extra...: a clear error, not a trace
        raise ValueError(f"cannot make Gymnasium env {env_id!r}: {exc}") from exc
    threshold = _threshold(env, threshold)
    obs_bounds = _bounds(gym, env_id, make_kwargs, obs_bounds, env_seed)
    brain = GymBrain(env.observation_space, env.action_space, config, brain_seed, obs_bounds)
    eval_envs = [gym.make(env_id, **make_kwargs) for _ in range(min(eval_episodes, 100))]
    curve: list[dict] = []
    run = GymRun(env_id, int(seed), curve, threshold, None)

    def evaluate(t: int, episodes: int) -> None:
        t0 = time.perf_counter()
        rets = evaluate_returns(None, brain.greedy_batch, eval_episodes, eval_seed, envs=eval_envs)
        run.eval_seconds += time.perf_counter() - t0
        row = {
            "env_steps": t,
            "episodes": episodes,
            "mean_return": float(np.mean(rets)),
            "std_return": float(np.std(rets)),
            "min_return": float(np.min(rets)),
            "max_return": float(np.max(rets)),
            "items": int(brain.brain.stats()["cases"]),
        }
        curve.append(row)
        ls = brain.brain.stats()["learner_stats"]
        if "state_weights" in ls:
            geo = {k: ls[k] for k in ("tau_s", "delta_s", "sigma_s")}
            run.geometry.append({"env_steps": t, **geo, "state_weights": ls["state_weights"]})
        if run.solved_at is None and threshold is not None and row["mean_return"] >= threshold:
            run.solved_at = t
        if progress is not None:
            progress.update(t, ret=f"{row['mean_return']:.1f}", episodes=episodes)

    evaluate(0, 0)
    obs, _ = env.reset(seed=env_seed)
    episodes = 0
    t0 = time.perf_counter()
    for t in range(1, steps + 1):
        obs2, r, term, trunc, _ = env.step(brain.act(obs))
        brain.reward(r, terminal=term, truncated=trunc, next_obs=obs2)
        obs = obs2
        if term or trunc:
            episodes += 1
            obs, _ = env.reset()
        if t % eval_every == 0 or t == steps:
            run.train_seconds += time.perf_counter() - t0
            evaluate(t, episodes)
            t0 = time.perf_counter()
            if stop_when_solved and run.solved_at is not None:
                break
    run.stats = brain.stats()
    box = brain.observation_box
    run.observation_box = {"low": box.low.tolist(), "high": box.high.tolist()}
    run.cpu_seconds = time.process_time() - cpu0
    env.close()
    for e in eval_envs:
        e.close()
    return run
