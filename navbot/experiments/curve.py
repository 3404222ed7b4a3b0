"""The "curve" experiment kind: Mountain-Car learning curves (the paper's Figures 2 and 3).

Several learners x seeds on one world under one schedule (constant, reversal, drift);
each task is one (learner, seed) run whose curve is written to ``curves/<task>.csv`` as it
arrives. Metrics and references are in ``curve_metrics``, plots in ``curve_plots``.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable
from pathlib import Path

from navbot.experiments.curve_metrics import CURVE_METRICS, curve_metrics, references
from navbot.experiments.harness import RunKind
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
LEARNER_KEYS = {"learner", "config", "steps", "episodes", "eval_every"}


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
        from navbot.learners import LEARNERS
        from navbot.schedules import schedule_from_dict
        from navbot.worlds import WORLDS

        ctx.only(raw, "", CURVE_KEYS)
        world = ctx.str(raw, "world", "", default="mountain-car", choices=set(WORLDS))
        world_options = ctx.table(
            raw, "world_options", "", allowed=set(raw.get("world_options", {}))
        )
        sched_raw = raw.get("schedule", {"kind": "constant"})
        if not isinstance(sched_raw, dict):
            ctx.fail("schedule", 'a table like {kind = "reversal", every = 5000}', sched_raw)
        try:
            schedule = schedule_from_dict(sched_raw)
        except (ValueError, TypeError) as exc:
            ctx.fail("schedule", f"a valid schedule ({exc})", show_got=False)
        seeds_raw = raw.get("seeds", 1)
        if isinstance(seeds_raw, list):
            if not seeds_raw or not all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds_raw
            ):
                ctx.fail("seeds", "an integer count >= 1 or an array of integers >= 0", seeds_raw)
            if len(set(seeds_raw)) != len(seeds_raw):
                ctx.fail("seeds", "distinct seeds", seeds_raw)
            seeds = list(seeds_raw)
        else:
            seeds = list(range(ctx.int(raw, "seeds", "", default=1)))
        top_steps = ctx.int(raw, "steps", "", optional=True)
        top_episodes = ctx.int(raw, "episodes", "", optional=True)
        eval_every = ctx.int(raw, "eval_every", "", default=5000)
        dense = ctx.table(raw, "dense_eval", "", allowed={"after", "every"})
        dense_eval = None
        if dense:
            dense_eval = {
                "after": ctx.int(dense, "after", "dense_eval"),
                "every": ctx.int(dense, "every", "dense_eval"),
            }
        opt = ctx.table(raw, "optimum", "", allowed={"enabled", "grid", "amplitudes"})
        amps = opt.get("amplitudes")
        if amps is not None and (
            not isinstance(amps, list)
            or not amps
            or not all(isinstance(a, int | float) and not isinstance(a, bool) for a in amps)
        ):
            ctx.fail("optimum.amplitudes", "a non-empty array of numbers", amps)
        optimum = {
            "enabled": ctx.bool(opt, "enabled", "optimum", True),
            "grid": ctx.int(opt, "grid", "optimum", minimum=11, default=1201),
            "amplitudes": [float(a) for a in amps] if amps else None,
        }
        learners_raw = raw.get("learners")
        if not isinstance(learners_raw, dict) or not learners_raw:
            ctx.fail("learners", "a table of learners, e.g. [learners.tabular]", learners_raw)
        learners = {}
        for label, lt in learners_raw.items():
            w = f"learners.{label}"
            if not isinstance(lt, dict):
                ctx.fail(w, "a table (learner, config, steps, episodes, eval_every)", lt)
            ctx.only(lt, w, LEARNER_KEYS)
            name = lt.get("learner", label)
            if not isinstance(name, str):
                ctx.fail(f"{w}.learner", "a learner registry name (string)", name)
            if name not in LEARNERS:
                raise _missing(ctx, f"{w}.learner" if "learner" in lt else w, name, LEARNERS)
            _, cfg_cls = LEARNERS[name]
            config = check_config(ctx, cfg_cls, lt.get("config", {}), f"{w}.config", name)
            steps = ctx.int(lt, "steps", w, optional=True)
            episodes = ctx.int(lt, "episodes", w, optional=True)
            if steps is None and episodes is None:
                steps, episodes = top_steps, top_episodes
            if steps is None and episodes is None:
                ctx.fail(
                    f"{w}.steps", "a budget: steps or episodes, here or at the top", show_got=False
                )
            learners[label] = {
                "learner": name,
                "config": config,
                "steps": steps,
                "episodes": episodes,
                "eval_every": ctx.int(lt, "eval_every", w, default=eval_every),
            }
        spec = {
            "world": world,
            "world_options": dict(world_options),
            "schedule": schedule.to_dict(),
            "seeds": seeds,
            "episode_cap": ctx.int(raw, "episode_cap", "", default=200),
            "eval_grid": ctx.int(raw, "eval_grid", "", default=50),
            "eval_cap": ctx.int(raw, "eval_cap", "", default=500),
            "level": ctx.number(raw, "level", "", lo=0, default=60.0),
            "final_fraction": ctx.number(raw, "final_fraction", "", lo=0, hi=1, default=0.1),
            "level_at_steps": ctx.int(raw, "level_at_steps", "", optional=True),
            "dense_eval": dense_eval,
            "stationary_baseline": ctx.bool(raw, "stationary_baseline", "", False),
            "drift_from_episode": ctx.int(raw, "drift_from_episode", "", minimum=0, default=0),
            "optimum": optimum,
            "learners": learners,
        }
        if spec["stationary_baseline"] and spec["schedule"]["kind"] == "constant":
            ctx.fail(
                "stationary_baseline", "false with a constant schedule (nothing to compare)", True
            )
        try:
            from navbot.worlds import make_world

            make_world(world, **world_options)
        except (TypeError, ValueError) as exc:
            ctx.fail("world_options", f"options accepted by world {world!r} ({exc})", world_options)
        return spec, list(learners)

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
