"""The "curve" experiment kind: Mountain-Car learning curves (the paper's Figures 2 and 3).

Several learners x seeds on one world under one schedule (constant, reversal, drift);
each task is one (learner, seed) run whose curve is written to ``curves/<task>.csv`` as it
arrives. Metrics and references are in ``curve_metrics``, plots in ``curve_plots``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from navbot.config import setting
from navbot.experiments.curve_metrics import CURVE_METRICS, curve_metrics, references
from navbot.experiments.kinds import RunKind
from navbot.experiments.loop import CURVE_FIELDS
from navbot.experiments.scenario import Ctx, MissingLearnerError, Scenario, check_config
from navbot.io import atomic_write_bytes

__all__ = ["CURVE", "CurveKind", "CSV_FIELDS", "curve_csv_bytes", "read_curve_csv"]

#: the CSV columns: the curve without wall time, so equal seeds give equal bytes
CSV_FIELDS = tuple(f for f in CURVE_FIELDS if f != "wall_seconds")
_INT_FIELDS = {"learning_steps", "episodes", "max_steps", "items"}


def curve_csv_bytes(rows: list[dict]) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for r in rows:
        w.writerow([int(r[k]) if k in _INT_FIELDS else repr(float(r[k])) for k in CSV_FIELDS])
    return buf.getvalue().encode()


def read_curve_csv(path: str | Path) -> list[dict]:
    with open(path, newline="") as f:
        return [
            {k: (int(v) if k in _INT_FIELDS else float(v)) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


# -- the "curve" experiment kind ----------------------------------------------------------
CURVE_KEYS = {
    "world",
    "world_options",
    "schedule",
    "seeds",
    "steps",
    "episodes",
    "eval_every",
    "episode_cap",
    "eval_grid",
    "eval_cap",
    "level",
    "level_at_steps",
    "final_fraction",
    "dense_eval",
    "stationary_baseline",
    "drift_from_episode",
    "optimum",
    "learners",
}


MAX_STEPS = 10**10
"""a learner's budget in learning steps, at most (a typo must not run for a year)"""


@dataclass(frozen=True)
class CurveSettings:
    """The curve kind's scalar keys at the top of a scenario file."""

    world: str = "mountain-car"
    """the world, a name of ``navbot.worlds.WORLDS``"""
    steps: int | None = setting(None, lo=1, hi=MAX_STEPS)
    """default budget in learning steps (a learner's own overrides it)"""
    episodes: int | None = setting(None, lo=1, hi=MAX_STEPS)
    """default budget in learning episodes"""
    eval_every: int = setting(5000, lo=1)
    """learning steps between greedy evaluations"""
    episode_cap: int = setting(200, lo=1, hi=1_000_000)
    """steps before a learning episode is cut (a respawn)"""
    eval_grid: int = setting(50, lo=1, hi=1000)
    """evaluation starts per axis (eval_grid**2 starts; 1000 is a million)"""
    eval_cap: int = setting(500, lo=1, hi=1_000_000)
    """steps before an evaluation episode counts as failed"""
    level: float = setting(60.0, lo=0)
    """greedy mean steps of ``steps_to_level``"""
    final_fraction: float = setting(0.1, lo=0, hi=1)
    """the last fraction of a run that ``final_mean_steps`` averages"""
    level_at_steps: int | None = setting(None, lo=1)
    """a common budget at which ``level_at_steps`` compares learners"""
    stationary_baseline: bool = False
    """also run each learner under a constant engine (drift ratio)"""
    drift_from_episode: int = setting(0, lo=0)
    """the episode from which the drift ratio is averaged"""


_SCALARS = tuple(f.name for f in dataclasses.fields(CurveSettings))


@dataclass(frozen=True)
class DenseEval:
    """Dense evaluation after each reversal (``dense_eval`` table)."""

    after: int = setting(lo=1, hi=1_000_000)
    """learning episodes after the reversal that are evaluated densely"""
    every: int = setting(lo=1, hi=1_000_000)
    """learning episodes between those evaluations"""


@dataclass(frozen=True)
class Optimum:
    """The value-iteration reference (``optimum`` table)."""

    enabled: bool = True
    """solve (or load from the cache) the optimum"""
    grid: int = setting(1201, lo=11, hi=4001)
    """value-iteration cells per axis"""
    amplitudes: tuple[float, ...] | None = setting(
        None, lo=0, lo_open=True, min_items=1, max_items=64
    )
    """engine amplitudes at which to solve it (default: from the schedule)"""


@dataclass(frozen=True)
class LearnerRun:
    """A ``[learners.<label>]`` table's own keys (its ``config`` is the learner's)."""

    learner: str | None = None
    """the learner registry name (default: the label)"""
    steps: int | None = setting(None, lo=1, hi=MAX_STEPS)
    """budget in learning steps"""
    episodes: int | None = setting(None, lo=1, hi=MAX_STEPS)
    """budget in learning episodes"""
    eval_every: int | None = setting(None, lo=1)
    """learning steps between greedy evaluations (default: the top-level one)"""


def _learner_tables(ctx: Ctx, learners: object) -> dict[str, dict]:
    if not isinstance(learners, dict) or not learners:
        ctx.fail("learners", "a table of learners, e.g. [learners.tabular]", learners)
    for label, lt in learners.items():
        if not isinstance(lt, dict):
            ctx.fail(
                f"learners.{label}", "a table (learner, config, steps, episodes, eval_every)", lt
            )
    return learners


class _Reporter:
    """Duck-typed ``Progress`` for ``train_run``: reports the fraction of the task done."""

    def __init__(self, report: Callable[[float], None], steps: int | None, episodes: int | None):
        self.report, self.steps, self.episodes = report, steps, episodes

    def update(self, done: int, force: bool = False, **fields) -> None:
        f = done / self.steps if self.steps else 0.0
        if self.episodes:
            f = max(f, int(fields.get("episodes", 0)) / self.episodes)
        self.report(min(f, 1.0))


class CurveKind(RunKind):
    """Learning curves of several learners x seeds on one world, under one schedule."""

    metrics = CURVE_METRICS

    # -- parsing ---------------------------------------------------------------------
    def parse(self, raw: dict, ctx: Ctx) -> tuple[dict, list[str]]:
        from navbot.schedules import schedule_from_dict
        from navbot.worlds import WORLDS

        ctx.only(raw, "", CURVE_KEYS)
        scalars = {k: raw[k] for k in _SCALARS if k in raw}
        top = ctx.read(CurveSettings, scalars, "")
        if top.world not in WORLDS:
            ctx.fail("world", f"one of {sorted(WORLDS)}", top.world)
        world_options = ctx.table(raw, "world_options", "", allowed=None)
        sched_raw = raw.get("schedule", {"kind": "constant"})
        if not isinstance(sched_raw, dict):
            ctx.fail("schedule", 'a table like {kind = "reversal", every = 5000}', sched_raw)
        try:
            schedule = schedule_from_dict(sched_raw)
        except (ValueError, TypeError) as exc:
            ctx.fail("schedule", f"a valid schedule ({exc})", show_got=False)
        dense = ctx.table(raw, "dense_eval", "", allowed=None)
        dense_eval = dataclasses.asdict(ctx.read(DenseEval, dense, "dense_eval")) if dense else None
        opt = ctx.read(Optimum, ctx.table(raw, "optimum", "", allowed=None), "optimum")
        learners = {
            label: self._learner(ctx, label, lt, top)
            for label, lt in _learner_tables(ctx, raw.get("learners")).items()
        }
        spec = {
            "world": top.world,
            "world_options": dict(world_options),
            "schedule": schedule.to_dict(),
            "seeds": ctx.seeds(raw),
            "episode_cap": top.episode_cap,
            "eval_grid": top.eval_grid,
            "eval_cap": top.eval_cap,
            "level": top.level,
            "final_fraction": top.final_fraction,
            "level_at_steps": top.level_at_steps,
            "dense_eval": dense_eval,
            "stationary_baseline": top.stationary_baseline,
            "drift_from_episode": top.drift_from_episode,
            "optimum": {
                "enabled": opt.enabled,
                "grid": opt.grid,
                "amplitudes": list(opt.amplitudes) if opt.amplitudes else None,
            },
            "learners": learners,
        }
        if top.stationary_baseline and spec["schedule"]["kind"] == "constant":
            ctx.fail(
                "stationary_baseline", "false with a constant schedule (nothing to compare)", True
            )
        try:
            from navbot.worlds import make_world

            make_world(top.world, **world_options)
        except (TypeError, ValueError) as exc:
            ctx.fail(
                "world_options", f"options accepted by world {top.world!r} ({exc})", world_options
            )
        return spec, list(learners)

    def _learner(self, ctx: Ctx, label: str, lt: dict, top: CurveSettings) -> dict:
        from navbot.learners import LEARNERS

        w = f"learners.{label}"
        name = lt.get("learner", label)
        if not isinstance(name, str):
            ctx.fail(f"{w}.learner", "a learner registry name (string)", name)
        if name not in LEARNERS:
            raise _missing(ctx, f"{w}.learner" if "learner" in lt else w, name, LEARNERS)
        own = ctx.read(LearnerRun, {k: v for k, v in lt.items() if k != "config"}, w)
        config = check_config(ctx, LEARNERS[name][1], lt.get("config", {}), f"{w}.config", name)
        steps, episodes = own.steps, own.episodes
        if steps is None and episodes is None:
            steps, episodes = top.steps, top.episodes
        if steps is None and episodes is None:
            ctx.fail(
                f"{w}.steps", "a budget: steps or episodes, here or at the top", show_got=False
            )
        return {
            "learner": name,
            "config": config,
            "steps": steps,
            "episodes": episodes,
            "eval_every": own.eval_every if own.eval_every is not None else top.eval_every,
        }

    # -- tasks -----------------------------------------------------------------------
    def tasks(self, scenario: Scenario) -> list[tuple[str, dict]]:
        spec = scenario.spec
        variants = [("main", spec["schedule"])]
        if spec["stationary_baseline"]:
            variants.append(("stationary", {"kind": "constant", "a0": spec["schedule"]["a0"]}))
        out = []
        for label, lt in spec["learners"].items():
            for variant, schedule in variants:
                for seed in spec["seeds"]:
                    run = label if variant == "main" else f"{label}@{variant}"
                    task = {
                        "kind": "curve",
                        "scenario": scenario.name,
                        "run": run,
                        "label": label,
                        "variant": variant,
                        "learner": lt["learner"],
                        "config": lt["config"],
                        "seed": seed,
                        "world": spec["world"],
                        "world_options": spec["world_options"],
                        "schedule": schedule,
                        "steps": lt["steps"],
                        "episodes": lt["episodes"],
                        "eval_every": lt["eval_every"],
                        "episode_cap": spec["episode_cap"],
                        "eval_grid": spec["eval_grid"],
                        "eval_cap": spec["eval_cap"],
                        "eval_episodes": _dense_episodes(spec, schedule, lt),
                    }
                    out.append((f"{run}-seed{seed}", task))
        # seed-major order: a run stopped early has every learner for its first seeds
        order = {seed: i for i, seed in enumerate(spec["seeds"])}
        return sorted(out, key=lambda t: order[t[1]["seed"]])

    # -- one run (in a worker) -----------------------------------------------------------
    def execute(self, task: dict, report: Callable[[float], None]) -> dict:
        from navbot.experiments.loop import seeds_for, train_run
        from navbot.learners import make_learner
        from navbot.schedules import schedule_from_dict
        from navbot.worlds import make_world

        t0, c0 = time.perf_counter(), time.process_time()
        world = make_world(task["world"], **task["world_options"])
        schedule = schedule_from_dict(task["schedule"])
        _, learner_seed = seeds_for(task["seed"])
        learner = make_learner(
            task["learner"],
            world.observation_space,
            world.action_space,
            task["config"],
            learner_seed,
        )
        rows = train_run(
            world,
            learner,
            task["steps"],
            task["eval_every"],
            task["seed"],
            schedule=schedule,
            episode_cap=task["episode_cap"],
            eval_grid=task["eval_grid"],
            eval_cap=task["eval_cap"],
            progress=_Reporter(report, task["steps"], task["episodes"]),
            total_episodes=task["episodes"],
            eval_episodes=task["eval_episodes"],
        )
        stats = {k: v for k, v in learner.stats().items() if isinstance(v, int | float | str)}
        return {
            "rows": [{k: r[k] for k in CSV_FIELDS} for r in rows],
            "wall_seconds": time.perf_counter() - t0,
            "cpu_seconds": time.process_time() - c0,  # load-independent, for sizing budgets
            "learner_stats": stats,
        }

    # -- results on disk ------------------------------------------------------------------
    def write_result(self, run_dir: Path, task_id: str, task: dict, value: dict) -> dict:
        """The curve goes to ``curves/<task>.csv``; the record keeps its last point."""
        rows = value.pop("rows")
        rec = {"csv": f"curves/{task_id}.csv", **_last_point(rows)}
        atomic_write_bytes(run_dir / rec["csv"], curve_csv_bytes(rows))
        return rec | value

    def recover(self, run_dir: Path, task_id: str, task: dict) -> dict | None:
        """A CSV on disk without its record (the run was stopped before writing it)."""
        path = run_dir / "curves" / f"{task_id}.csv"
        if not path.is_file():
            return None
        rec = {"csv": f"curves/{task_id}.csv", **_last_point(read_curve_csv(path))}
        return rec | {"wall_seconds": None, "cpu_seconds": None, "recovered_from_csv": True}

    # -- metrics, references, plots ------------------------------------------------------
    def report(
        self, scenario: Scenario, run_dir: Path, records: list[dict], make_plots: bool = True
    ) -> dict:
        from navbot.experiments.curve_plots import plot_run

        spec = scenario.spec
        curves: dict[str, dict[int, list[dict]]] = {}
        for rec in records:
            if rec["ok"]:
                curves.setdefault(rec["run"], {})[rec["seed"]] = read_curve_csv(
                    run_dir / rec["csv"]
                )
        refs = references(spec)
        metrics = {}
        for label in scenario.labels:
            if label not in curves:
                continue
            runs = [curves[label][s] for s in sorted(curves[label])]
            base = curves.get(f"{label}@stationary")
            metrics[label] = curve_metrics(spec, runs, base, refs)
            if base:
                metrics[f"{label}@stationary"] = curve_metrics(
                    spec, [base[s] for s in sorted(base)], None, refs
                )
        plots = plot_run(scenario, run_dir, curves, refs) if make_plots else []
        return {"metrics": metrics, "references": refs, "plots": plots}


def _last_point(rows: list[dict]) -> dict:
    last = rows[-1]
    return {
        "final_mean_steps": last["mean_steps"],
        "learning_steps": last["learning_steps"],
        "episodes": last["episodes"],
    }


def _missing(ctx: Ctx, where: str, name: str, learners) -> MissingLearnerError:
    return MissingLearnerError(
        f"{ctx.path}: {ctx.name(where)}: expected a registered learner, one of "
        f"{sorted(learners)}, got {name!r} (not available in this checkout)"
    )


def _dense_episodes(spec: dict, schedule: dict, lt: dict) -> list[int]:
    """Episode counts at which to evaluate densely: after each reversal of the engine."""
    dense = spec["dense_eval"]
    if not dense or schedule["kind"] != "reversal":
        return []
    horizon = lt["episodes"] or lt["steps"]  # an episode has at least one step
    out = []
    for cp in range(schedule["every"], horizon + 1, schedule["every"]):
        # two evaluations before the change too: the level before is a median of three
        out.extend(range(cp - 2 * dense["every"], cp + dense["after"] + 1, dense["every"]))
    return sorted(set(out))


CURVE = CurveKind()
