"""Scenario assertions ([expect], claims' holds_if) evaluated on a run's results."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Check", "evaluate_check", "metric_value"]

_REF = re.compile(
    r"^(?:(?P<scn>[A-Za-z0-9_.-]+):)?(?P<label>[A-Za-z0-9_-]+)(?:\*(?P<f>[0-9.eE+-]+))?$"
)


@dataclass(frozen=True)
class Check:
    """``label.metric`` below/above ``bound`` (a number, or another learner's same metric)."""

    label: str
    metric: str
    op: str
    """'below' or 'above'"""
    bound: float | None
    """the bound when it is a number"""
    ref_label: str | None = None
    """the other learner whose metric is the bound"""
    ref_scenario: str | None = None
    """another scenario (its latest run), for cross-scenario claims"""
    factor: float = 1.0
    """the other learner's metric is multiplied by this"""

    def describe(self) -> str:
        if self.ref_label is None:
            rhs = f"{self.bound:g}"
        else:
            rhs = (f"{self.ref_scenario}:" if self.ref_scenario else "") + self.ref_label
            rhs += "" if self.factor == 1.0 else f" x {self.factor:g}"
        return f"{self.label}.{self.metric} {'<' if self.op == 'below' else '>'} {rhs}"


def metric_value(results: dict, label: str, metric: str) -> float | None:
    m = results.get("metrics", {}).get(label, {}).get(metric)
    return None if m is None else m.get("median")


def _missing(results: dict, label: str, metric: str) -> str | None:
    """Why a label's metric cannot be compared: a metric the run never computed must fail the
    check, not rank as +inf like a step count that was never reached."""
    metrics = results.get("metrics", {}).get(label, {})
    if metric in metrics:
        return None
    known = ", ".join(sorted(metrics)) or "none"
    return f"{label!r} has no metric {metric!r} in this run (its metrics: {known})"


def evaluate_check(
    check: Check, results: dict, other: Callable[[str], dict | None] | None = None
) -> dict:
    """Evaluate one bound on a run's results; None values rank as +inf (never reached)."""

    def unjudged(value, ok, why: str) -> dict:
        # ok None: a run is missing (not evaluated); ok False: the check itself cannot hold
        return {"check": check.describe(), "value": value, "bound": None, "ok": ok, "why": why}

    lhs = metric_value(results, check.label, check.metric)
    if check.label not in results.get("metrics", {}):
        return unjudged(None, None, f"no finished run of {check.label!r}")
    missing = _missing(results, check.label, check.metric)
    if missing:
        return unjudged(None, False, missing)
    if check.ref_label is None:
        rhs = check.bound
    else:
        src = (
            results
            if check.ref_scenario is None
            else (other(check.ref_scenario) if other else None)
        )
        if src is None:
            return unjudged(lhs, None, f"no run of scenario {check.ref_scenario!r} found")
        if check.ref_label not in src.get("metrics", {}):
            return unjudged(lhs, None, f"no finished run of {check.ref_label!r}")
        missing = _missing(src, check.ref_label, check.metric)
        if missing:
            return unjudged(lhs, False, missing)
        ref = metric_value(src, check.ref_label, check.metric)
        rhs = None if ref is None else ref * check.factor
    lv = math.inf if lhs is None else lhs
    rv = math.inf if rhs is None else rhs
    ok = lv < rv if check.op == "below" else lv > rv
    if lhs is None and rhs is None:
        ok = False
    return {"check": check.describe(), "value": lhs, "bound": rhs, "ok": bool(ok)}
