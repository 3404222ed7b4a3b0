"""The scenario kind "arena": learners x seeds of ``train_arena``, metrics over seeds, plots.

The experiment itself (training, evaluation schedule, metrics) is in
``navbot.experiments.arena_train``; evaluation on fixed pairs and the mid-run changes in
``navbot.experiments.arena_eval``. Names of both are re-exported here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from navbot.config import config_from_dict, setting
from navbot.experiments.arena_eval import (
    apply_change,
    check_change,
    eval_pairs,
    evaluate,
    goal_metrics,
)
from navbot.experiments.arena_train import ROW_FIELDS, ArenaRun, ratio, rows_csv, train_arena
from navbot.experiments.harness import ok_records_by_label
from navbot.experiments.kinds import RunKind
from navbot.worlds.arena import Arena, ArenaConfig

__all__ = [
    "ARENA",
    "ArenaKind",
    "ArenaRun",
    "ROW_FIELDS",
    "apply_change",
    "eval_pairs",
    "evaluate",
    "goal_metrics",
    "train_arena",
]

MAX_EVAL_GOALS = 1000
MAX_EVAL_BOTS = 256


def _fits(ctx, w: str, lt: dict, arena: Arena, change, minutes: float, eval_goals: int) -> None:
    """What would fail only mid-run, checked on the built arena before anything starts: the
    change names a door or obstacle of the layout, at a time within the budget, and the
    layout holds ``eval_goals`` evaluation pairs."""
    where = f"{w}.change" if "change" in lt else "change"
    if change is not None:
        if change["at_minutes"] >= minutes:
            ctx.fail(f"{where}.at_minutes", f"a time before the budget's end ({minutes} min)",
                     change["at_minutes"])  # fmt: skip
        try:
            apply_change(arena, change)
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            ctx.fail(where, f"a change this layout can make ({exc})", show_got=False)
    try:
        eval_pairs(arena, eval_goals, 0)
    except ValueError as exc:
        ctx.fail("eval_goals", f"as many pairs as the layout holds ({exc})", eval_goals)


@dataclass(frozen=True)
class ArenaSettings:
    """The arena kind's scalar keys at the top of a scenario file."""

    minutes: float = setting(30.0, lo=1e-6)
    """learning budget in simulated game minutes"""
    eval_every: float = setting(5.0, lo=1e-6)
    """game minutes between greedy evaluations"""
    eval_goals: int = setting(40, lo=1, hi=MAX_EVAL_GOALS)
    """(start, goal) pairs per evaluation"""
    eval_bots: int = setting(8, lo=1, hi=MAX_EVAL_BOTS)
    """bots driven in parallel during an evaluation"""
    floor_success: float = setting(0.95, lo=0, hi=1)
    """the success floor"""
    floor_efficiency: float = setting(1.5, lo=1)
    """the efficiency floor"""
    baselines: bool = True
    """also evaluate A*+steering and the straight-line reference on the same pairs"""
    tuned_baseline: bool = False
    """also evaluate A*+steering re-tuned on each phase's pairs"""
    traces: bool = True
    """keep the paths of the final evaluation for trace plots"""
    after_every: float | None = setting(None, lo=1e-6)
    """game minutes between the evaluations after a change (None: eval_every / 5)"""


@dataclass(frozen=True)
class ArenaLearnerRun:
    """A learner table's own scalars (None: the file's value)."""

    minutes: float | None = setting(None, lo=1e-6)
    """its own training budget"""
    floor_success: float | None = setting(None, lo=0)
    """its own floor success rate"""
    floor_efficiency: float | None = setting(None, lo=0)
    """its own floor efficiency"""


_TOP_TABLES = {"seeds", "world", "change", "learners"}
_LEARNER_TABLES = {"learner", "config", "world", "change"}


# -- the scenario kind "arena" -------------------------------------------------------------
ARENA_KEYS = {
    "seeds",
    "minutes",
    "eval_every",
    "eval_goals",
    "eval_bots",
    "floor_success",
    "floor_efficiency",
    "baselines",
    "tuned_baseline",
    "traces",
    "after_every",
    "world",
    "change",
    "learners",
}
ARENA_LEARNER_KEYS = {
    "learner",
    "config",
    "world",
    "minutes",
    "change",
    "floor_success",
    "floor_efficiency",
}
ARENA_METRICS = {
    "success",
    "efficiency",
    "collisions_per_min",
    "minutes_to_floor",
    "recovery_goals",
    "recovery_minutes",
    "success_after_change",
    "success_gain",
    "astar_success",
    "astar_efficiency",
    "astar_collisions_per_min",
    "straight_success",
    "straight_efficiency",
    "straight_collisions_per_min",
    "random_success",
    "items",
    "mean_time",
    "time_ratio",
    "tuned_time_ratio",
    "astar_mean_time",
    "straight_mean_time",
    "tuned_success",
    "tuned_efficiency",
    "tuned_mean_time",
    "tuned_collisions_per_min",
    "recovery_goals_level",
    "astar_success_loss",
    "astar_time_change",
    "shielded",
}


def _learner(ctx, w: str, label: str, lt, world: dict, base: dict) -> dict:
    """One ``[learners.<label>]`` table, checked against its built arena."""
    from navbot.experiments.scenario import check_config
    from navbot.learners import LEARNERS

    if not isinstance(lt, dict):
        ctx.fail(w, "a table (learner, config, world, minutes)", lt)
    ctx.only(lt, w, ARENA_LEARNER_KEYS)
    name = lt.get("learner", label)
    if not isinstance(name, str) or name not in LEARNERS:
        ctx.fail(f"{w}.learner", f"a learner in {sorted(LEARNERS)}", name)
    config = check_config(ctx, LEARNERS[name][1], lt.get("config", {}), f"{w}.config", name)
    over = lt.get("world", {})
    if not isinstance(over, dict):
        ctx.fail(f"{w}.world", "a table of arena options", over)
    wcfg = {**world, **over}
    mine = ctx.read(ArenaLearnerRun, {k: v for k, v in lt.items() if k not in _LEARNER_TABLES}, w)
    own = dict(base)
    own["change"] = lt.get("change", base["change"])
    for key in ("floor_success", "floor_efficiency"):
        if getattr(mine, key) is not None:
            own[key] = getattr(mine, key)
    try:
        ArenaRun(**{**own, "world": wcfg, "learner": name, "learner_config": config})
        arena = Arena(dict(wcfg), seed=0)
    except ValueError as exc:
        ctx.fail(f"{w}.world", f"valid arena options ({exc})", show_got=False)
    minutes = base["minutes"] if mine.minutes is None else mine.minutes
    _fits(ctx, w, lt, arena, own["change"], minutes, base["eval_goals"])
    return {
        "learner": name,
        "config": config,
        "world": wcfg,
        "minutes": minutes,
        "change": own["change"],
        "floor_success": own["floor_success"],
        "floor_efficiency": own["floor_efficiency"],
    }


class ArenaKind(RunKind):
    """``kind = "arena"``: arena runs (learners x seeds), metrics over seeds, a plot."""

    metrics = ARENA_METRICS

    def parse(self, raw: dict, ctx) -> tuple[dict, list[str]]:
        ctx.only(raw, "", ARENA_KEYS)
        seeds = ctx.seeds(raw)  # bounded count, distinct
        world = ctx.table(raw, "world", "", allowed={f for f in ArenaConfig.__dataclass_fields__})
        try:
            config_from_dict(ArenaConfig, world, "world")
            Arena(dict(world), seed=0)
        except ValueError as exc:
            ctx.fail("world", f"valid arena options ({exc})", show_got=False)
        change = raw.get("change")
        if change is not None:
            try:
                check_change(change)
            except ValueError as exc:
                ctx.fail("change", f"a valid change ({exc})", show_got=False)
        top = ctx.read(ArenaSettings, {k: v for k, v in raw.items() if k not in _TOP_TABLES}, "")
        base = {**dataclasses.asdict(top), "change": change}
        _fits(ctx, "", {}, Arena(dict(world), seed=0), change, base["minutes"], base["eval_goals"])
        learners_raw = raw.get("learners")
        if not isinstance(learners_raw, dict) or not learners_raw:
            ctx.fail("learners", "a table of learners, e.g. [learners.case-based]", learners_raw)
        learners = {
            label: _learner(ctx, f"learners.{label}", label, lt, world, base)
            for label, lt in learners_raw.items()
        }
        return {**base, "seeds": seeds, "learners": learners}, list(learners)

    def tasks(self, scenario) -> list[tuple[str, dict]]:
        spec = scenario.spec
        out = []
        for label, lt in spec["learners"].items():
            keys = (
                "eval_every",
                "eval_goals",
                "eval_bots",
                "baselines",
                "tuned_baseline",
                "traces",
                "after_every",
            )
            run = {k: spec[k] for k in keys if k in spec}
            run |= {k: lt[k] for k in ("change", "floor_success", "floor_efficiency")}
            run |= {
                "world": lt["world"],
                "learner": lt["learner"],
                "learner_config": lt["config"],
                "minutes": lt["minutes"],
            }
            for seed in spec["seeds"]:
                task = {"kind": "arena", "run": label, "label": label, "seed": seed, "arena": run}
                out.append((f"{label}-seed{seed}", task))
        return out

    def execute(self, task: dict, report: Callable[[float], None]) -> dict:
        import time

        t0 = time.perf_counter()
        res = train_arena(ArenaRun(**task["arena"]), task["seed"], report)
        return {
            "arena_rows": res["rows"],
            "baselines": res["baselines"],
            "arena": res["summary"],
            "traces": res["traces"],
            "wall_seconds": time.perf_counter() - t0,
        }

    def write_result(self, run_dir, task_id: str, task: dict, value: dict) -> dict:
        from navbot.io import atomic_write_bytes

        csv = f"curves/{task_id}.csv"  # the record keeps the rows: the baselines are not in it
        atomic_write_bytes(run_dir / csv, _csv(value["arena_rows"]))
        return {"csv": csv, **value}

    def report(self, scenario, run_dir, records: list[dict], make_plots: bool = True) -> dict:
        from navbot.experiments import metrics as M

        per = ok_records_by_label(records, "arena_rows")
        metrics = {}
        for label in scenario.labels:
            recs = sorted(per.get(label, []), key=lambda r: r["seed"])
            if not recs:
                continue
            vals: dict[str, list] = {m: [] for m in ARENA_METRICS}
            for r in recs:
                _seed_values(vals, r)
            metrics[label] = {k: M.aggregate(v) for k, v in vals.items() if v}
            metrics[label]["per_seed"] = {k: v for k, v in vals.items() if v}
        plots = []
        if make_plots and per:
            from navbot.render.arena_plots import plot_curves, plot_traces

            plots = plot_curves(run_dir, per) + plot_traces(run_dir, per)
        return {"metrics": metrics, "plots": plots}


def _seed_values(vals: dict[str, list], r: dict) -> None:
    """Append one seed record's final metrics (learner and baselines) to ``vals``."""
    s, b = r["arena"], r["baselines"]
    last = b.get("after", b.get("before", {}))
    vals["success"].append(s["final_success"])
    vals["efficiency"].append(s["final_efficiency"])
    vals["collisions_per_min"].append(s["final_collisions_per_min"])
    vals["minutes_to_floor"].append(s["minutes_to_floor"])
    vals["mean_time"].append(s.get("final_mean_time"))
    vals["time_ratio"].append(s.get("time_ratio"))
    for k in (
        "recovery_goals",
        "recovery_minutes",
        "success_after_change",
        "recovery_goals_level",
        "shielded",
    ):
        if k in s:
            vals[k].append(s[k])
    if "astar_tuned" in last:
        vals["tuned_time_ratio"].append(s.get("tuned_time_ratio"))
    for ref in ("astar", "straight"):
        if ref in last:
            vals[f"{ref}_mean_time"].append(last[ref].get("mean_time"))
    if "astar_tuned" in last:
        t = last["astar_tuned"]
        for k in ("success", "efficiency", "mean_time", "collisions_per_min"):
            vals[f"tuned_{k}"].append(t.get(k))
    if "before" in b and "after" in b:  # the fixed-gain baseline's loss
        a0, a1 = b["before"]["astar"], b["after"]["astar"]
        vals["astar_success_loss"].append(a0["success"] - a1["success"])
        vals["astar_time_change"].append(ratio(a1["mean_time"], a0["mean_time"]))
    for ref in ("astar", "straight", "random"):
        if ref in last:
            vals[f"{ref}_success"].append(last[ref]["success"])
            if ref != "random":
                vals[f"{ref}_efficiency"].append(last[ref]["efficiency"])
    for ref in ("astar", "straight"):
        if ref in last:
            vals[f"{ref}_collisions_per_min"].append(last[ref]["collisions_per_min"])
    if "random" in last and s["final_success"] is not None:
        vals["success_gain"].append(s["final_success"] - last["random"]["success"])
    vals["items"].append(r["arena_rows"][-1]["items"])


_csv = rows_csv  # the name the harness test imports


ARENA = ArenaKind()
