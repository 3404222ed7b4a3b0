"""The learner interface every navbot learner implements, and the shared helpers.

A learner sees one transition at a time (``learn``), picks actions for one state (``act``)
or greedy actions for many (``greedy_actions``, used by the evaluation protocol). It knows
nothing about worlds, episodes or rendering; the experiment loop and NavBrain drive it.

Actions are in the action space's own format: an ``int`` index for ``Discrete``, a float
array of shape ``(k,)`` for ``Box``. ``greedy_actions`` returns ``(n,)`` int64 or
``(n, k)`` float64.

Episode memory: a learner whose ``learn`` keeps state between the transitions of one
episode (eligibility traces, Sarsa's pending next action) sets ``agent_memory = True``
and implements ``select_agent(agent_id)``, which makes that agent's memory current;
``end_episode`` then clears the current agent's memory only. NavBrain, which serves many
agents, selects the agent before each of its ``learn``/``act``/``end_episode`` calls.
One-step learners ignore agents.

Persistence: ``get_state()`` returns a flat ``dict[str, np.ndarray]`` of plain dtypes
(rng state included), ``set_state(d)`` restores it exactly, so a restored learner continues
bit-for-bit. ``config`` is a dataclass whose fields are JSON-serializable.

Optional abilities have defaults here, so callers (NavBrain) never probe with hasattr:
``act_batch`` (one ``act`` per state), ``explain`` (Q and the greedy action), ``plan``
(no planning: 0 replays). A learner overrides what it does better.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from navbot.config import config_from_dict  # noqa: F401  (re-exported: its old home)
from navbot.spaces import Box, Discrete

__all__ = ["Learner", "config_from_dict", "rng_state_array", "rng_from_state_array"]


class Learner(ABC):
    """Abstract base: the learn-step interface shared by all learners."""

    #: registry name, e.g. "tabular", "case-based"
    name: str = "learner"
    #: True if learn() keeps per-episode memory that must be one per agent (see above)
    agent_memory: bool = False

    def __init__(self, observation_space: Box, action_space: Box | Discrete, config, seed: int):
        if not isinstance(observation_space, Box):
            raise ValueError(
                f"{self.name} needs a Box observation space, got {type(observation_space).__name__}"
            )
        if not isinstance(action_space, Box | Discrete):
            raise ValueError(
                f"{self.name} needs a Box or Discrete action space, got "
                f"{type(action_space).__name__}"
            )
        self.observation_space = observation_space
        self.action_space = action_space
        self.config = config
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    @abstractmethod
    def act(self, state: np.ndarray, explore: bool = True) -> Any:
        """An action for one state: exploratory if ``explore``, else greedy."""

    @abstractmethod
    def learn(self, state, action, reward: float, next_state, terminal: bool) -> float:
        """One transition. ``terminal`` means no bootstrap from ``next_state``. Returns the TD
        error."""

    def end_episode(self) -> None:
        """Continuity breaks here (terminal or truncated): clear traces, if any."""

    def select_agent(self, agent_id: int | str) -> None:
        """Make ``agent_id``'s episode memory current (``agent_memory`` learners only)."""

    @abstractmethod
    def greedy_actions(self, states: np.ndarray) -> np.ndarray:
        """Greedy actions for a batch of states, shape (n, d)."""

    def q_values(self, states: np.ndarray) -> np.ndarray:
        """Q over the learner's action grid for a batch of states, shape (n, N), if defined."""
        raise NotImplementedError(f"{self.name} does not expose a Q grid")

    # -- optional abilities: defaults here, a learner overrides what it does faster -------
    def act_batch(self, states: np.ndarray, explore: bool = True) -> np.ndarray:
        """Actions for a batch of states, one ``act`` each in order (a learner with a
        vectorized path overrides this; it must draw the same random numbers)."""
        return np.array([self.act(s, explore) for s in np.asarray(states)])

    def explain(self, state: np.ndarray) -> dict:
        """Why the greedy action for ``state``: at least ``q`` (Q over the action grid) and
        ``best_action``; learners with cases add ``case_ids``, ``centres``, ``weights``,
        ``q_cases`` and ``action_grid``. Changes nothing."""
        s = np.asarray(state, dtype=np.float64)
        q = np.asarray(self.q_values(s[None])[0], dtype=np.float64)
        return {"q": q, "best_action": self.greedy_actions(s[None])[0]}

    def plan(self, max_updates: int | None = None, max_seconds: float | None = None) -> int:
        """Spend idle time on planning; returns the replays done (0: this learner does not
        plan). At least one of the two limits must be given."""
        if max_updates is None and max_seconds is None:
            raise ValueError("plan needs max_updates or max_seconds (or both)")
        return 0

    def stats(self) -> dict:
        """Size and counters: at least ``items`` (stored cases/points/cells) and ``bytes``."""
        return {}

    def get_state(self) -> dict[str, np.ndarray]:
        raise NotImplementedError(f"{self.name} does not support saving")

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        raise NotImplementedError(f"{self.name} does not support loading")


def rng_state_array(rng: np.random.Generator) -> np.ndarray:
    """The generator's full state as a uint8 array of JSON (no pickle)."""
    return np.frombuffer(json.dumps(rng.bit_generator.state).encode(), dtype=np.uint8).copy()


#: the bit generators a saved rng state may name (never looked up by the saved name)
BIT_GENERATORS = {
    "PCG64": np.random.PCG64,
    "PCG64DXSM": np.random.PCG64DXSM,
    "MT19937": np.random.MT19937,
    "Philox": np.random.Philox,
    "SFC64": np.random.SFC64,
}


def rng_from_state_array(arr: np.ndarray) -> np.random.Generator:
    """The generator saved by ``rng_state_array``; a bad state raises ValueError."""
    arr = np.asarray(arr)
    if arr.dtype != np.uint8 or arr.ndim != 1 or arr.size > 65536:
        raise ValueError(
            f"rng state must be a 1-D uint8 array of JSON, got {arr.dtype} {arr.shape}"
        )
    try:
        state = json.loads(bytes(arr).decode(), parse_constant=_no_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"rng state is not readable JSON ({exc})") from exc
    name = state.get("bit_generator") if isinstance(state, dict) else None
    if not isinstance(name, str) or name not in BIT_GENERATORS:
        raise ValueError(
            f"rng state names bit generator {name!r}; expected one of {sorted(BIT_GENERATORS)}"
        )
    bitgen = BIT_GENERATORS[name]()
    try:
        bitgen.state = state
    except (TypeError, ValueError, KeyError, OverflowError, IndexError) as exc:
        raise ValueError(f"rng state for {name} is invalid ({type(exc).__name__}: {exc})") from exc
    return np.random.Generator(bitgen)


def _no_constant(name: str):
    raise ValueError(f"JSON constant {name} is not allowed")
