"""NavBrain's input checks: spaces, agent ids, flags and rewards, before anything changes.

Every check raises a ``ValueError`` that names the value. ``REWARD_LIMIT`` bounds a reward
and an agent's reward summed between two acts: a reward that would push the sum past it is
refused at that call, so no agent is ever left with a sum the learner cannot take.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from navbot.spaces import Box, Discrete, check_array

__all__ = ["REWARD_LIMIT", "as_space"]

#: rewards, and an agent's reward summed between two acts, stay within +-REWARD_LIMIT:
#: far beyond any game's scale, far below where the learners' arithmetic would overflow
REWARD_LIMIT = 1e100
_ID_MIN, _ID_MAX = -(2**63), 2**63 - 1


def _inside_check(low: np.ndarray, high: np.ndarray):
    """A fast ``x -> low <= x <= high`` (False on NaN) for one float64 vector.

    Up to 3-D the test runs unrolled on Python floats, up to 8-D as a loop over them:
    cheaper than numpy calls on tiny arrays; it runs on every tick.
    """
    lo, hi = low.tolist(), high.tolist()
    if len(lo) == 1:
        (l0,), (h0,) = lo, hi
        return lambda x: l0 <= x.item() <= h0
    if len(lo) == 2:
        (l0, l1), (h0, h1) = lo, hi

        def inside2(x: np.ndarray) -> bool:
            x0, x1 = x.tolist()
            return l0 <= x0 <= h0 and l1 <= x1 <= h1

        return inside2
    if len(lo) == 3:
        (l0, l1, l2), (h0, h1, h2) = lo, hi

        def inside3(x: np.ndarray) -> bool:
            x0, x1, x2 = x.tolist()
            return l0 <= x0 <= h0 and l1 <= x1 <= h1 and l2 <= x2 <= h2

        return inside3
    if len(lo) <= 8:  # still cheaper on Python floats than two numpy reductions
        bounds = tuple(zip(lo, hi))

        def inside_n(x: np.ndarray) -> bool:
            for v, (lo_t, hi_t) in zip(x.tolist(), bounds):
                if not lo_t <= v <= hi_t:
                    return False
            return True

        return inside_n
    return lambda x: bool(np.all(x >= low)) and bool(np.all(x <= high))


def as_space(desc, what: str = "space") -> Box | Discrete:
    """A navbot space from a Box/Discrete, a plain dict, or a Gymnasium-like space object.

    Dicts: ``{"low": [...], "high": [...], "names": [...]}`` (a box) or
    ``{"n": 3, "values": [...]}`` (discrete actions 0..n-1); ``"kind"`` may be given. A
    bare int ``n`` means ``{"n": n}``.
    """
    if isinstance(desc, Box | Discrete):
        return desc
    if isinstance(desc, int | np.integer) and not isinstance(desc, bool | np.bool_):
        desc = {"n": int(desc)}  # a bare action count
    try:
        if isinstance(desc, Mapping):
            d = dict(desc)
            is_discrete = "n" in d or d.get("kind") == "discrete"
            allowed = {"kind", "n", "values"} if is_discrete else {"kind", "low", "high", "names"}
            unknown = sorted(set(d) - allowed)
            if unknown:
                raise ValueError(f"unknown key(s) {unknown}; expected some of {sorted(allowed)}")
            if is_discrete:
                if d.get("kind", "discrete") != "discrete":
                    raise ValueError(f"kind {d['kind']!r} does not fit the key 'n'")
                return Discrete(d["n"], tuple(float(v) for v in d.get("values", ())))
            if d.get("kind", "box") != "box" or "low" not in d or "high" not in d:
                raise ValueError("a box needs 'low' and 'high' (a discrete space needs 'n')")
            return Box(
                check_array("low", d["low"]),
                check_array("high", d["high"]),
                tuple(str(n) for n in d.get("names", ())),
            )
        # Gymnasium-like objects, by duck typing (navbot does not import gymnasium here)
        if hasattr(desc, "n") and not hasattr(desc, "low"):
            if int(getattr(desc, "start", 0)) != 0:
                raise ValueError("a discrete space must start at 0")
            return Discrete(int(desc.n))
        if hasattr(desc, "low") and hasattr(desc, "high"):
            return Box(check_array("low", desc.low), check_array("high", desc.high))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"bad {what} {desc!r}: {exc}") from exc
    raise ValueError(
        f"bad {what} {desc!r}: expected a navbot Box/Discrete or a dict like "
        "{'low': [...], 'high': [...]} or {'n': 3}"
    )


def _check_agent_id(agent_id):
    if isinstance(agent_id, np.integer):
        return int(agent_id)
    if isinstance(agent_id, bool) or not isinstance(agent_id, int | str):
        raise ValueError(f"agent_id must be an int or a str, got {agent_id!r}")
    if isinstance(agent_id, str) and len(agent_id) > 1000:
        raise ValueError(f"agent_id strings are at most 1000 characters, got {len(agent_id)}")
    if isinstance(agent_id, int) and not _ID_MIN <= agent_id <= _ID_MAX:
        raise ValueError(f"agent_id ints must fit in 64 bits, got {agent_id}")
    return agent_id


def _check_flag(name: str, value) -> bool:
    if value is True or value is False or isinstance(value, np.bool_):
        return bool(value)
    raise ValueError(f"{name} must be a bool, got {value!r}")


def _check_reward(r) -> float:
    if isinstance(r, bool) or not isinstance(r, int | float | np.integer | np.floating):
        raise ValueError(f"reward must be a real number, got {r!r}")
    try:
        r = float(r)
    except OverflowError as exc:
        raise ValueError(f"reward {str(r)[:20]}... is too large for a float") from exc
    if not math.isfinite(r):
        raise ValueError(f"reward must be finite, got {r!r}")
    return r


def _check_sum(agent_id, total: float, r: float) -> None:
    """Refuse a reward that would push the agent's summed reward out of range."""
    if not -REWARD_LIMIT <= total <= REWARD_LIMIT:
        raise ValueError(
            f"reward {r!r} for agent {agent_id!r} would make its summed reward {total!r}, "
            f"beyond +-{REWARD_LIMIT:g}; nothing was added"
        )
