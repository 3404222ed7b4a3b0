"""One task runner for every experiment kind: tasks -> backend -> a result sink.

A run kind (``RunKind``) supplies six hooks: ``parse`` (its keys of a scenario file),
``tasks`` (plain-data tasks, one per run), ``execute`` (one task, in a worker),
``write_result`` (a finished task's files in the run folder; returns its record),
``recover`` (a record rebuilt from files that have none, for ``--resume``) and ``report``
(metrics and plots from the run folder). ``run_tasks`` is the loop every caller shares
(backend, progress, failures); ``run_scenario`` is it with the run folder as its sink, and
the sweep (``navbot.experiments.sweep``) is it with its own sink.

Run folder layout::

    runs/<scenario>-<timestamp>/
        scenario.toml        the file as given
        curves/<task>.csv    one per finished run (the kind decides the columns)
        summary.json         config, seeds, versions, wall time per run, metrics, checks
        *.png                the kind's plots
"""

from __future__ import annotations

import dataclasses
import json
import platform
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from datetime import datetime
from pathlib import Path

import numpy as np

from navbot.experiments.kinds import RunKind, execute_task, get_kind
from navbot.extras import require
from navbot.io import atomic_write_json
from navbot.progress import Progress

__all__ = ["RunKind", "run_tasks", "run_scenario", "resumable", "default_run_dir", "versions"]


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    try:
        nav = version("navbot")
    except PackageNotFoundError:
        nav = "unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "navbot": nav,
        "git": commit or "unknown",
        "platform": platform.platform(),
    }


def default_run_dir(scenario, root: str | Path = "runs", suffix: str = "") -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{scenario.name}{'-quick' if scenario.quick else ''}{suffix}-{stamp}"


# -- the loop --------------------------------------------------------------------------------
def run_tasks(
    tasks: Iterable[tuple[str, dict]],
    sink: Callable[[object], None],
    *,
    label: str,
    backend: str = "local",
    workers: int = 2,
    retries: int = 1,
    show_progress: bool = True,
    stream=None,
    describe: Callable[[dict], str] = lambda task: "",
) -> int:
    """Run ``tasks`` on a backend; hand each ``TaskResult`` to ``sink`` as it arrives.

    Prints a progress line (runs done, running, failed) and each failure's error; returns
    the number of failed tasks."""
    from navbot.experiments.backends import make_backend

    stream = stream or sys.stderr
    tasks = list(tasks)
    fractions: dict[str, float] = {}
    progress = Progress(
        1000 * len(tasks), label, stream, enabled=show_progress, unit="runs", per=1000
    )
    done = failed = 0

    def show(force: bool = False) -> None:
        running = sum(1 for f in fractions.values() if f < 1.0)
        progress.update(
            int(1000 * sum(fractions.values())),
            force=force,
            finished=done,
            running=running,
            failed=failed,
        )

    def on_progress(task_id: str, f: float) -> None:
        if fractions.get(task_id) == 1.0:  # a late report of a finished task
            return
        fractions[task_id] = min(float(f), 0.999)  # 1.0 only once the result is in
        show()

    with make_backend(backend, execute_task, workers=workers, retries=retries) as be:
        for tid, task in tasks:
            be.submit(tid, task)
        for res in be.results(on_progress=on_progress):
            fractions[res.task_id] = 1.0
            done += 1
            if not res.ok:
                failed += 1
                print(
                    f"\n{label}: task {res.task_id}{describe(res.task)} failed after "
                    f"{res.attempts} attempt(s):\n{res.error}",
                    file=stream,
                )
            sink(res)
            show(force=True)
    progress.close(finished=done, running=0, failed=failed)
    return failed


# -- resume ----------------------------------------------------------------------------------
def _same_setup(prev_spec: dict, cur_spec: dict) -> bool:
    # seeds may differ; a key added to the spec since (None = its old behaviour) may too
    return (
        bool(prev_spec)
        and all(
            prev_spec.get(k) == v
            for k, v in cur_spec.items()
            if k != "seeds" and not (k not in prev_spec and v is None)
        )
        and not (set(prev_spec) - set(cur_spec))
    )


def _files_there(run_dir: Path, rec: dict) -> bool:
    return "csv" not in rec or (run_dir / rec["csv"]).is_file()


def resumable(run_dir: Path, scenario, kind: RunKind, tasks: list[tuple[str, dict]]) -> list[dict]:
    """Finished runs of an earlier attempt in ``run_dir`` that match a task of this one:
    their records (same task, files on disk), then whatever ``kind.recover`` rebuilds from
    files that have no record, when the setup is the same."""
    path = run_dir / "summary.json"
    if not path.exists():
        return []
    try:
        prev = json.loads(path.read_text())
    except json.JSONDecodeError:
        return []
    by_id = dict(tasks)
    same = _same_setup(prev.get("scenario", {}).get("spec", {}), scenario.spec)
    kept = []
    for rec in prev.get("runs", []):
        task = by_id.get(rec.get("task"))
        if task is None or not rec.get("ok") or not _files_there(run_dir, rec):
            continue
        if rec.get("task_spec", task) != task or ("task_spec" not in rec and not same):
            continue
        kept.append(rec)
    have = {r["task"] for r in kept}
    for tid, task in tasks:
        if tid in have or not same:
            continue
        rec = kind.recover(run_dir, tid, task)
        if rec is not None:
            kept.append(_record(tid, task, True, None) | rec)
    return kept


def ok_records_by_label(records: list[dict], field: str) -> dict[str, list[dict]]:
    """The records that succeeded and carry ``field``, grouped by label in arrival order
    (the kinds' report hooks sort them by seed where the order matters)."""
    per: dict[str, list[dict]] = {}
    for rec in records:
        if rec.get("ok") and field in rec:
            per.setdefault(rec["label"], []).append(rec)
    return per


def _record(task_id: str, task: dict, ok: bool, attempts: int | None) -> dict:
    return {
        "task": task_id,
        "run": task.get("run", task_id),
        "label": task.get("label"),
        "seed": task.get("seed"),
        "ok": ok,
        "attempts": attempts,
        "task_spec": task,
    }


# -- a scenario into a run folder ------------------------------------------------------------
def run_scenario(
    scenario,
    out: str | Path | None = None,
    backend: str = "local",
    workers: int = 2,
    retries: int = 1,
    show_progress: bool = True,
    stream=None,
    make_plots: bool = True,
    resume: bool = False,
    report_only: bool = False,
) -> tuple[Path, dict]:
    """Run every task of ``scenario``; write the run folder; return (folder, summary).

    With ``resume``, runs already finished in ``out`` (same task, files on disk) are kept and
    only the others run, so a long experiment can be completed in pieces. ``report_only``
    (implies ``resume``) runs nothing: metrics, plots and claims from the runs on disk; the
    status is then "partial" if some runs are missing.
    """
    from navbot.experiments.checks import evaluate_check

    resume = resume or report_only
    kind = get_kind(scenario.kind)
    if make_plots:  # fail before the runs, not after them
        require("matplotlib", "the run's plots")
    run_dir = Path(out) if out is not None else default_run_dir(scenario)
    (run_dir / "curves").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(scenario.path, run_dir / "scenario.toml")
    tasks = kind.tasks(scenario)
    kept = resumable(run_dir, scenario, kind, tasks) if resume else []
    kept_ids = {r["task"] for r in kept}
    tasks = [(tid, t) for tid, t in tasks if tid not in kept_ids]
    missing = [tid for tid, _ in tasks] if report_only else []
    if report_only:
        tasks = []
    t0 = time.perf_counter()
    summary = {
        "scenario": scenario.to_dict(),
        "run_dir": str(run_dir),
        "seeds": scenario.spec.get("seeds"),
        "versions": versions(),
        "started": datetime.now().isoformat(timespec="seconds"),
        "backend": {"name": backend, "workers": workers, "retries": retries},
        "status": "running",
        "runs": list(kept),
        "resumed_runs": sorted(kept_ids),
    }
    atomic_write_json(run_dir / "summary.json", summary)

    def sink(res) -> None:
        rec = _record(res.task_id, res.task, res.ok, res.attempts)
        if res.ok:
            rec.update(kind.write_result(run_dir, res.task_id, res.task, res.value))
        else:
            rec["error"] = res.error
        summary["runs"].append(rec)
        atomic_write_json(run_dir / "summary.json", summary)

    run_tasks(
        tasks,
        sink,
        label=scenario.name,
        backend=backend,
        workers=workers,
        retries=retries,
        show_progress=show_progress,
        stream=stream,
    )
    summary["runs"].sort(key=lambda r: r["task"])
    summary["wall_seconds"] = time.perf_counter() - t0
    summary.update(kind.report(scenario, run_dir, summary["runs"], make_plots=make_plots))
    summary["expect"] = [evaluate_check(c, summary) for c in scenario.expect]
    summary["claims"] = [
        {k: v for k, v in c.items() if k != "checks"}
        | {"checks": [dataclasses.asdict(ch) for ch in c["checks"]]}
        for c in scenario.claims
    ]
    failures = [r for r in summary["runs"] if not r["ok"]]
    summary["status"] = "failed" if failures else "partial" if missing else "done"
    summary["missing_runs"] = missing
    summary["finished"] = datetime.now().isoformat(timespec="seconds")
    atomic_write_json(run_dir / "summary.json", summary)
    return run_dir, summary
