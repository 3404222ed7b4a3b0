"""Parameter sweeps: the cross product of learner-config overrides, x seeds, on any backend.

A sweep takes a ``"curve"`` scenario, one of its learners and a grid such as
``tau_s=0.05,0.1;alpha=0.2,0.5``. Each configuration is that learner's scenario config with
the grid values put over it; every (configuration, seed) pair is one task. Only the swept
learner runs. Which learner: ``learner=`` (a label of the scenario, or a registry name used
by exactly one label); else the scenario's only learner; else the one learner whose config
has every grid key. A key that several learners have is ambiguous and refused (name one).

Configurations are ranked by a metric, median over seeds, lower is better:

- ``"auc"`` (default): time-averaged greedy mean steps over the run (area under the curve);
- ``"final"``: greedy mean steps over the last ``final_fraction`` of the run;
- ``"steps_to_level"``: first learning step with greedy mean steps <= ``level``; a seed that
  never gets there ranks after every seed that does.

The scenario names it in an optional table::

    [sweep]
    metric = "steps_to_level"
    level = 60            # default: the scenario's own ``level``

Results stream to the sweep folder as they arrive: each curve to ``curves/<task>.csv`` and
one JSON line per run to ``runs.jsonl``; only per-run metric values stay in memory, so a
sweep of thousands of runs needs no more driver memory than a few curves. At the end:
``sweep.csv`` and ``sweep.md`` (the ranking), ``heatmap.png`` (2-D grids), ``summary.json``.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import math
import shutil
import sys
import time
import typing
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from navbot.config import ConfigError, parse_text
from navbot.experiments import metrics as M
from navbot.experiments import scenario as S
from navbot.io import atomic_write_bytes, atomic_write_json

__all__ = [
    "SWEEP_METRICS",
    "SweepSettings",
    "parse_grid",
    "typed_grid",
    "resolve_learner",
    "load_sweep",
    "configurations",
    "run_sweep",
]

SWEEP_METRICS, SweepSettings = S.SWEEP_METRICS, S.SweepSettings  # [sweep] is in the file


# -- the grid ------------------------------------------------------------------------------
def parse_grid(text: str) -> list[tuple[str, list[str]]]:
    """``"a=1,2;b=x"`` -> ``[("a", ["1", "2"]), ("b", ["x"])]``: syntax only, values as text.

    Raises a ValueError naming the offending key or value: a part without ``=``, an empty
    key, a key given twice, an empty value list or an empty value."""
    if not isinstance(text, str):
        raise ValueError(f"--grid: expected a string like 'alpha=0.1,0.5;bins=50', got {text!r}")
    out: list[tuple[str, list[str]]] = []
    for part in text.split(";"):
        if not part.strip():
            continue
        if "=" not in part:
            raise ValueError(f"--grid: {part.strip()!r} has no '=' (expected KEY=V1,V2,...)")
        key, _, vals = part.partition("=")
        key = key.strip()
        if not key:
            raise ValueError(f"--grid: {part.strip()!r} has an empty key")
        if any(k == key for k, _ in out):
            raise ValueError(f"--grid: key {key!r} is given twice")
        values = [v.strip() for v in vals.split(",")]
        if all(not v for v in values):
            raise ValueError(f"--grid: key {key!r} has an empty list of values")
        if any(not v for v in values):
            raise ValueError(f"--grid: key {key!r} has an empty value in {vals.strip()!r}")
        out.append((key, values))
    if not out:
        raise ValueError(f"--grid: no KEY=V1,V2,... in {text!r}")
    return out


def _parse_value(key: str, text: str, hint: Any) -> Any:
    try:
        return parse_text(hint, text, f"--grid: {key}")
    except ConfigError as exc:
        if "cannot be given as text" in exc.detail:
            msg = f"--grid: key {key!r} has a type ({hint}) that a grid cannot sweep"
            raise ValueError(msg) from None
        raise ValueError(str(exc)) from None


def typed_grid(
    grid: Sequence[tuple[str, Sequence[str]]], cfg_cls: type, learner: str
) -> list[tuple[str, list]]:
    """Parse each grid value by the type of its field in ``cfg_cls`` (a learner config)."""
    hints = typing.get_type_hints(cfg_cls)
    names = [f.name for f in dataclasses.fields(cfg_cls)]
    out = []
    for key, texts in grid:
        if key not in names:
            raise ValueError(
                f"--grid: {key!r} is not a setting of learner {learner!r} "
                f"(its settings: {', '.join(names)})"
            )
        values = [_parse_value(key, t, hints[key]) for t in texts]
        for i, v in enumerate(values):
            if v in values[:i]:
                raise ValueError(f"--grid: key {key!r} lists the value {texts[i]!r} twice")
        out.append((key, values))
    return out


def configurations(grid: Sequence[tuple[str, Sequence[Any]]]) -> list[dict]:
    """The cross product of the grid, first key slowest, in the order given."""
    keys = [k for k, _ in grid]
    return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in grid))]


# -- the scenario ------------------------------------------------------------------------------
def load_sweep(
    path: str | Path, quick: bool = False, seeds: int | None = None
) -> tuple[S.Scenario, SweepSettings]:
    """Load a scenario and its ``[sweep]`` settings (defaults when the table is absent)."""
    path = Path(path)
    settings = S.Ctx(str(path)).read(SweepSettings, S.read_toml(path).get("sweep", {}), "sweep")
    scenario = S.load_scenario(path, quick=quick, seeds=seeds)  # it ignores [sweep]
    if scenario.kind != "curve":
        raise S.ScenarioError(f'{path}: kind: a sweep needs kind "curve", got {scenario.kind!r}')
    return scenario, settings


def resolve_learner(scenario: S.Scenario, keys: Sequence[str], learner: str | None = None) -> str:
    """The label of the learner a grid sweeps (see the module docstring for the rule)."""
    from navbot.learners import LEARNERS

    entries = scenario.spec["learners"]
    if learner is not None:
        if learner in entries:
            return learner
        by_name = [lab for lab, lt in entries.items() if lt["learner"] == learner]
        if len(by_name) == 1:
            return by_name[0]
        raise ValueError(
            f"--learner {learner!r}: expected a learner label of {scenario.name}, one of "
            f"{sorted(entries)}"
            + (f" ({learner!r} is the learner of several: {by_name})" if by_name else "")
        )
    if len(entries) == 1:
        return next(iter(entries))

    def has_all(label: str) -> bool:
        fields = {f.name for f in dataclasses.fields(LEARNERS[entries[label]["learner"]][1])}
        return all(k in fields for k in keys)

    fits = [lab for lab in entries if has_all(lab)]
    if len(fits) == 1:
        return fits[0]
    if not fits:
        raise ValueError(
            f"--grid: no learner of {scenario.name} has all of the keys {list(keys)} "
            f"(learners: {sorted(entries)})"
        )
    raise ValueError(
        f"--grid: the keys {list(keys)} belong to several learners of {scenario.name} "
        f"({', '.join(fits)}); choose one with --learner"
    )


# -- per-run metrics ---------------------------------------------------------------------------
def run_metrics(rows: Sequence[dict], spec: dict, level: float) -> dict:
    """The three ranking metrics of one curve, plus its final success rate."""
    return {
        "auc": M.area_under_curve(rows),
        "final": M.final_level(rows, spec["final_fraction"]),
        "steps_to_level": M.steps_to_level(rows, level),
        "final_success": M.final_level(rows, spec["final_fraction"], y="success"),
        "learning_steps": int(rows[-1]["learning_steps"]),
    }


def _rank_key(entry: dict) -> tuple:
    # ties (e.g. no seed ever reached the level) go to fewer such seeds, then to the AUC
    def inf(v):
        return math.inf if v is None else v

    return (inf(entry["median"]), entry["never"], inf(entry["auc_median"]), entry["config"])


# -- the sweep -----------------------------------------------------------------------------------
def run_sweep(
    scenario: S.Scenario,
    grid: Sequence[tuple[str, Sequence[str]]],
    learner: str | None = None,
    settings: SweepSettings | None = None,
    out: str | Path | None = None,
    backend: str = "local",
    workers: int = 2,
    retries: int = 1,
    show_progress: bool = True,
    stream=None,
    resume: bool = False,
    report_only: bool = False,
) -> tuple[Path, dict]:
    """Run every (configuration, seed) of ``grid`` (as ``parse_grid`` returns it) for one
    learner of ``scenario``; write the sweep folder; return (folder, summary).

    ``resume`` keeps the runs of ``out`` whose record in ``runs.jsonl`` is the same task with
    its CSV on disk; ``report_only`` runs nothing and ranks what is there."""
    from navbot.experiments.curve import curve_csv_bytes
    from navbot.experiments.harness import run_tasks, versions
    from navbot.extras import require
    from navbot.learners import LEARNERS

    require("matplotlib", "the sweep's heatmap")  # fail before the runs, not after them
    stream = stream or sys.stderr
    settings = settings or SweepSettings()
    if scenario.kind != "curve":
        raise ValueError(f"a sweep needs a scenario of kind 'curve', got {scenario.kind!r}")
    label = resolve_learner(scenario, [k for k, _ in grid], learner)
    spec = copy.deepcopy(scenario.spec)
    spec["stationary_baseline"] = False  # a sweep ranks the learner under the schedule only
    lt = spec["learners"][label]
    cfg_cls = LEARNERS[lt["learner"]][1]
    axes = typed_grid(grid, cfg_cls, label)
    configs = configurations(axes)
    level = float(settings.level if settings.level is not None else spec["level"])
    ctx = S.Ctx("--grid")
    merged = [
        S.check_config(
            ctx, cfg_cls, {**lt["config"], **c}, f"learners.{label}.config", lt["learner"]
        )
        for c in configs
    ]
    tasks: list[tuple[str, dict]] = []
    width = len(str(len(configs) - 1))
    for k, cfg in enumerate(merged):
        one = {**spec, "learners": {label: {**lt, "config": cfg}}}
        sc = dataclasses.replace(scenario, spec=one, labels=[label])
        for _, task in S.get_kind("curve").tasks(sc):
            task["sweep_config"] = k
            tasks.append((f"c{k:0{width}d}-seed{task['seed']}", task))

    run_dir = Path(out) if out is not None else _default_dir(scenario, label)
    (run_dir / "curves").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(scenario.path, run_dir / "scenario.toml")
    summary: dict = {
        "scenario": scenario.to_dict(),
        "learner": {"label": label, "name": lt["learner"], "base_config": lt["config"]},
        "grid": [[k, v] for k, v in axes],
        "configs": configs,
        "metric": settings.metric,
        "metric_means": SWEEP_METRICS[settings.metric],
        "level": level,
        "seeds": spec["seeds"],
        "versions": versions(),
        "backend": {"name": backend, "workers": workers, "retries": retries},
        "started": datetime.now().isoformat(timespec="seconds"),
        "status": "running",
    }
    atomic_write_json(run_dir / "summary.json", summary)

    t0 = time.perf_counter()
    # per-run metric values only; curves live on disk
    records: list[dict] = _resumed(run_dir, tasks) if resume or report_only else []
    have = {r["task"] for r in records}
    todo = [] if report_only else [(tid, t) for tid, t in tasks if tid not in have]
    summary["resumed_runs"] = sorted(have)
    summary["missing_runs"] = [tid for tid, _ in tasks if tid not in have] if report_only else []

    with open(run_dir / "runs.jsonl", "w") as log:
        for rec in records:  # what a resumed sweep keeps, first
            log.write(json.dumps(rec, sort_keys=True) + "\n")

        def sink(res) -> None:
            rec = {
                "task": res.task_id,
                "config": res.task["sweep_config"],
                "seed": res.task["seed"],
                "ok": res.ok,
                "attempts": res.attempts,
                "task_spec": res.task,
            }
            if res.ok:
                rows = res.value.pop("rows")
                rec["csv"] = f"curves/{res.task_id}.csv"
                atomic_write_bytes(run_dir / rec["csv"], curve_csv_bytes(rows))
                rec.update(run_metrics(rows, spec, level))
                del rows  # the curve is on disk; keep only its metrics
                rec["wall_seconds"] = res.value.get("wall_seconds")
                rec["cpu_seconds"] = res.value.get("cpu_seconds")
            else:
                rec["error"] = res.error
            log.write(json.dumps(rec, sort_keys=True) + "\n")
            log.flush()
            records.append(rec)

        run_tasks(
            todo,
            sink,
            label=f"sweep {scenario.name}",
            backend=backend,
            workers=workers,
            retries=retries,
            show_progress=show_progress,
            stream=stream,
            describe=lambda task: f" {configs[task['sweep_config']]}",
        )

    ranking = rank(records, configs, settings.metric)
    records.sort(key=lambda r: (r["config"], r["seed"]))
    summary["wall_seconds"] = time.perf_counter() - t0
    summary["ranking"] = ranking
    summary["runs"] = records
    summary["failed"] = [r["task"] for r in records if not r["ok"]]
    summary["files"] = write_tables(run_dir, axes, ranking, settings.metric, level)
    if len(axes) == 2:
        plot_heatmap(
            run_dir / "heatmap.png", scenario.name, label, axes, ranking, settings.metric, level
        )
        summary["files"].append("heatmap.png")
    missing = summary["missing_runs"]
    summary["status"] = "failed" if summary["failed"] else "partial" if missing else "done"
    summary["finished"] = datetime.now().isoformat(timespec="seconds")
    atomic_write_json(run_dir / "summary.json", summary)
    return run_dir, summary


def _resumed(run_dir: Path, tasks: list[tuple[str, dict]]) -> list[dict]:
    """Records of ``runs.jsonl`` in ``run_dir`` that are one of ``tasks``, with their CSV."""
    by_id = dict(tasks)
    out: dict[str, dict] = {}
    path = run_dir / "runs.jsonl"
    lines = path.read_text().splitlines() if path.is_file() else []
    for line in lines:
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short when the sweep was stopped
        tid = rec.get("task") if isinstance(rec, dict) else None
        if tid not in by_id or not rec.get("ok") or rec.get("task_spec") != by_id[tid]:
            continue
        if (run_dir / rec.get("csv", "")).is_file():
            out[tid] = rec
    return list(out.values())


def _default_dir(scenario: S.Scenario, label: str, root: str | Path = "runs") -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    quick = "-quick" if scenario.quick else ""
    return Path(root) / f"{scenario.name}{quick}-sweep-{label}-{stamp}"


def rank(records: Sequence[dict], configs: Sequence[dict], metric: str) -> list[dict]:
    """One entry per configuration, best first: the metric over seeds and the other metrics'
    medians; a configuration whose runs all failed ranks last."""
    entries = []
    for k, cfg in enumerate(configs):
        ok = [r for r in records if r["config"] == k and r["ok"]]
        agg = M.aggregate([r[metric] for r in ok])
        entry = {
            "config": k,
            "values": cfg,
            "median": agg["median"] if ok else None,
            "min": agg["min"] if ok else None,
            "max": agg["max"] if ok else None,
            "seeds": len(ok),
            "never": agg["n_missing"],
            "failed": sum(1 for r in records if r["config"] == k and not r["ok"]),
        }
        for m in SWEEP_METRICS:
            entry[f"{m}_median"] = M.aggregate([r[m] for r in ok])["median"] if ok else None
        entries.append(entry)
    entries.sort(key=_rank_key)
    for i, e in enumerate(entries, 1):
        e["rank"] = i
    return entries


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_tables(
    run_dir: Path,
    axes: Sequence[tuple[str, Sequence]],
    ranking: Sequence[dict],
    metric: str,
    level: float,
) -> list[str]:
    """``sweep.csv`` and ``sweep.md``: the ranking, one row per configuration."""
    import csv
    import io

    keys = [k for k, _ in axes]
    others = [m for m in SWEEP_METRICS if m != metric]
    head = [
        "rank",
        "config",
        *keys,
        f"{metric} median",
        f"{metric} min",
        f"{metric} max",
        "seeds",
        "never",
        "failed",
        *(f"{m} median" for m in others),
    ]

    def row(e: dict, md: bool = False) -> list[str]:
        vals = [
            e["rank"],
            e["config"],
            *(e["values"][k] for k in keys),
            e["median"],
            e["min"],
            e["max"],
            e["seeds"],
            e["never"],
            e["failed"],
            *(e[f"{m}_median"] for m in others),
        ]
        out = [_fmt(v) for v in vals]
        if md and e["seeds"]:  # None among steps_to_level values means "never reached"
            out = [o or ("never" if "steps_to_level" in h else o) for o, h in zip(out, head)]
        return out

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for e in ranking:
        w.writerow(row(e))
    atomic_write_bytes(run_dir / "sweep.csv", buf.getvalue().encode())
    note = f"level {level:g}; " if metric == "steps_to_level" else ""
    md = [
        f"Ranked by `{metric}` ({SWEEP_METRICS[metric]}; {note}median over seeds, lower is "
        "better; `never`: seeds that never reached the level, ranked last).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join("---" for _ in head) + "|",
    ]
    md += ["| " + " | ".join(row(e, md=True)) + " |" for e in ranking]
    atomic_write_bytes(run_dir / "sweep.md", ("\n".join(md) + "\n").encode())
    return ["sweep.csv", "sweep.md"]


def plot_heatmap(
    path: Path,
    name: str,
    label: str,
    axes: Sequence[tuple[str, Sequence]],
    ranking: Sequence[dict],
    metric: str,
    level: float,
) -> None:
    """The metric's median over seeds on the 2-D grid (rows: first key), best cell framed."""
    from navbot.extras import require

    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (k1, v1), (k2, v2) = axes
    z = np.full((len(v1), len(v2)), np.nan)
    by_config = {e["config"]: e for e in ranking}
    for k in range(len(v1) * len(v2)):
        e = by_config[k]
        z[k // len(v2), k % len(v2)] = np.nan if e["median"] is None else e["median"]
    fig, ax = plt.subplots(figsize=(1.2 * len(v2) + 3, 0.8 * len(v1) + 2))
    cmap = matplotlib.colormaps["viridis_r"].with_extremes(bad="lightgray")
    im = ax.imshow(np.ma.masked_invalid(z), cmap=cmap, aspect="auto")
    for i in range(len(v1)):
        for j in range(len(v2)):
            ax.text(
                j,
                i,
                "never" if np.isnan(z[i, j]) else f"{z[i, j]:.4g}",
                ha="center",
                va="center",
                fontsize=8,
                # dark cells (high values in viridis_r) get white text
                color="w" if not np.isnan(z[i, j]) and im.norm(z[i, j]) > 0.6 else "k",
            )
    best = ranking[0]["config"]
    if ranking[0]["median"] is not None:
        ax.add_patch(
            plt.Rectangle(
                (best % len(v2) - 0.5, best // len(v2) - 0.5), 1, 1, fill=False, ec="red", lw=2
            )
        )
    ax.set_xticks(range(len(v2)), [_fmt(v) for v in v2])
    ax.set_yticks(range(len(v1)), [_fmt(v) for v in v1])
    ax.set_xlabel(k2)
    ax.set_ylabel(k1)
    what = metric + (f" (level {level:g})" if metric == "steps_to_level" else "")
    ax.set_title(f"{name}: {label}, median {what} over seeds (lower is better)", fontsize=9)
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
