"""Experiment kinds: the hooks a kind provides (``RunKind``) and the registry of kinds.

``KINDS`` maps a scenario's ``kind`` to ``"module:attribute"`` of its ``RunKind``, imported
on first use, so this module imports no kind (and no kind imports the loader's registry).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path

__all__ = ["RunKind", "KINDS", "get_kind", "execute_task"]


class RunKind:
    """What an experiment kind provides to the loader and the harness.

    ``parse``, ``tasks`` and ``execute`` are required; the defaults of the others keep a
    task's value in its record, recover nothing and report nothing."""

    #: metric names usable in assertions
    metrics: set[str] = set()

    def parse(self, raw: dict, ctx) -> tuple[dict, list[str]]:
        """Validate the kind's keys of ``raw``; return (spec, learner labels)."""
        raise NotImplementedError

    def tasks(self, scenario) -> list[tuple[str, dict]]:
        """(task id, plain-data task) for every run of the experiment."""
        raise NotImplementedError

    def execute(self, task: dict, report: Callable[[float], None]) -> dict:
        """Run one task (in a worker); return plain data."""
        raise NotImplementedError

    def write_result(self, run_dir: Path, task_id: str, task: dict, value: dict) -> dict:
        """Write a finished task's files; return what its record keeps (plain data)."""
        return dict(value)

    def recover(self, run_dir: Path, task_id: str, task: dict) -> dict | None:
        """A record rebuilt from a task's files when the summary has none (else None)."""
        return None

    def report(self, scenario, run_dir: Path, records: list[dict], make_plots: bool = True) -> dict:
        """Metrics (and plots) from the run folder: merged into ``summary.json``."""
        return {}


#: experiment kind -> "module:attribute" of its RunKind (imported on first use)
KINDS: dict[str, str] = {
    "curve": "navbot.experiments.curve:CURVE",
    "arena": "navbot.experiments.arena:ARENA",
    "gym": "navbot.experiments.gym_kind:GYM",
}


def get_kind(name: str) -> RunKind:
    if name not in KINDS:
        raise ValueError(f"unknown experiment kind {name!r}; expected one of {sorted(KINDS)}")
    module, attr = KINDS[name].split(":")
    return getattr(importlib.import_module(module), attr)


def execute_task(task: dict, report: Callable[[float], None]) -> dict:
    """The backends' task function: dispatch a plain task to its experiment kind."""
    return get_kind(task["kind"]).execute(task, report)
