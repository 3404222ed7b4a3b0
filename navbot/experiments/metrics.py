"""Metrics of learning curves: final level, area under the curve, steps to a level, recovery
after an engine reversal, loss under a drifting engine.

A curve is a list of rows (dicts) with at least ``learning_steps``, ``episodes``,
``amplitude`` and ``mean_steps`` (the greedy mean steps of the evaluation protocol), as
``train_run`` returns them or as read back from a run's CSV. Lower ``mean_steps`` is better.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "final_level",
    "area_under_curve",
    "steps_to_level",
    "recovery_after_changes",
    "drift_ratio",
    "aggregate",
]


def _xy(curve: Sequence[dict], y: str = "mean_steps") -> tuple[np.ndarray, np.ndarray]:
    if len(curve) == 0:
        raise ValueError("empty curve: need at least one evaluation row")
    x = np.array([float(r["learning_steps"]) for r in curve])
    v = np.array([float(r[y]) for r in curve])
    if np.any(np.diff(x) < 0):
        raise ValueError("curve rows must be ordered by learning_steps")
    return x, v


def final_level(curve: Sequence[dict], fraction: float = 0.1, y: str = "mean_steps") -> float:
    """Mean of ``y`` over the evaluations in the last ``fraction`` of the learning steps
    (at least the last evaluation): the level the learner has settled at."""
    if not 0 <= fraction <= 1:
        raise ValueError(f"fraction must lie in [0, 1], got {fraction!r}")
    x, v = _xy(curve, y)
    keep = x >= x[-1] * (1.0 - fraction)
    keep[-1] = True
    return float(v[keep].mean())


def area_under_curve(curve: Sequence[dict], y: str = "mean_steps", from_steps: float = 0) -> float:
    """Time-average of ``y`` over learning steps (trapezoids from ``from_steps`` to the end),
    i.e. the area under the curve divided by its length. One row: that row's value."""
    x, v = _xy(curve, y)
    keep = x >= from_steps
    x, v = x[keep], v[keep]
    if len(x) == 0:
        raise ValueError(f"no evaluation at or after learning step {from_steps}")
    if len(x) == 1 or x[-1] == x[0]:
        return float(v.mean())
    return float(np.sum((v[1:] + v[:-1]) * np.diff(x)) / 2.0 / (x[-1] - x[0]))


def steps_to_level(curve: Sequence[dict], level: float, y: str = "mean_steps") -> int | None:
    """First learning step at which ``y <= level``; None if never reached."""
    x, v = _xy(curve, y)
    hit = np.nonzero(v <= level)[0]
    return int(x[hit[0]]) if hit.size else None


def recovery_after_changes(
    curve: Sequence[dict], change_points: Sequence[int], tolerance: float = 0.1, n_before: int = 3
) -> list[dict]:
    """Recovery after each sudden change (an engine reversal at learning episode ``cp``).

    The level before the change is the median of the last ``n_before`` evaluations made with
    the old engine (episodes <= cp and the old amplitude): one greedy evaluation is noisy.
    Recovery is the number of learning episodes after ``cp`` until an evaluation with the new
    engine is back within ``tolerance`` (10 %) of that level; None when it never is before
    the next change or the end of the run. Its resolution is the gap, in episodes, between
    evaluations after the change, also returned.
    """
    rows = list(curve)
    out = []
    cps = sorted(int(c) for c in change_points)
    for k, cp in enumerate(cps):
        nxt = cps[k + 1] if k + 1 < len(cps) else math.inf
        before = [r for r in rows if int(r["episodes"]) < cp]
        if not before:
            continue
        old_sign = math.copysign(1.0, float(before[-1]["amplitude"]))

        def is_new(r: dict, cp: int = cp, nxt: float = nxt, old_sign: float = old_sign) -> bool:
            e = int(r["episodes"])
            if e == cp:  # end of episode cp-1 (old engine) or mid episode cp (new)
                return math.copysign(1.0, float(r["amplitude"])) != old_sign
            return cp < e < nxt

        pre = [r for r in rows if int(r["episodes"]) <= cp and not is_new(r)]
        post = [r for r in rows if is_new(r)]
        if not post:
            continue
        level = float(np.median([float(r["mean_steps"]) for r in pre[-n_before:]]))
        recovered = next(
            (r for r in post if float(r["mean_steps"]) <= level * (1 + tolerance)), None
        )
        eps = [cp] + [int(r["episodes"]) for r in post]
        gaps = np.diff(eps)
        out.append(
            {
                "episode": cp,
                "level_before": level,
                "worst_after": float(max(float(r["mean_steps"]) for r in post)),
                "recovery_episodes": None if recovered is None else int(recovered["episodes"]) - cp,
                "resolution_episodes": int(np.max(gaps[:10])) if gaps.size else None,
            }
        )
    return out


def drift_ratio(curve: Sequence[dict], stationary: Sequence[dict], from_episode: int = 0) -> float:
    """Time-averaged greedy steps of the drifting run over those of the stationary run
    (same learner config), both from learning episode ``from_episode`` on. 1.0 = no loss."""

    def tail(c: Sequence[dict]) -> list[dict]:
        t = [r for r in c if int(r["episodes"]) >= from_episode]
        if not t:
            raise ValueError(f"no evaluation at or after learning episode {from_episode}")
        return t

    a = tail(curve)
    b = tail(stationary)
    return area_under_curve(a, from_steps=a[0]["learning_steps"]) / area_under_curve(
        b, from_steps=b[0]["learning_steps"]
    )


def aggregate(values: Sequence[float | int | None]) -> dict:
    """Median, min, max over seeds. ``None`` (never reached / never recovered) ranks as worse
    than any value: it counts as +inf in the median and max, which are then None."""
    vals = np.array([math.inf if v is None else float(v) for v in values], dtype=float)

    def fin(v: float) -> float | None:
        return None if not math.isfinite(v) else float(v)

    return {
        "median": fin(float(np.median(vals))) if vals.size else None,
        "min": fin(float(np.min(vals))) if vals.size else None,
        "max": fin(float(np.max(vals))) if vals.size else None,
        "n": int(vals.size),
        "n_missing": int(np.sum(~np.isfinite(vals))),
    }
