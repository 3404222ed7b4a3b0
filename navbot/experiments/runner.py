"""The multi-seed experiment harness: run a scenario, stream results to a run folder.

``run_scenario`` turns a scenario into plain tasks (one per learner and seed), runs them on
a backend (``navbot.experiments.backends``), writes each curve to CSV as it arrives, then
lets the experiment kind compute metrics and plots, checks the scenario's expectations and
writes ``summary.json``. ``CURVE`` is the ``"curve"`` kind: the Mountain-Car learning curve
of the paper's Figures 2 and 3, with reversal and drift schedules.

Run folder layout::

    runs/<scenario>-<timestamp>/
        scenario.toml        the file as given
        curves/<label>-seed<k>.csv            (and <label>@stationary-seed<k>.csv for drift)
        summary.json         config, seeds, versions, wall time per run, metrics, checks
        curves.png           (and recovery.png / drift-optimum.png when they apply)
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import platform
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

import numpy as np

from navbot.experiments import metrics as M
from navbot.experiments.loop import CURVE_FIELDS
from navbot.experiments.scenario import (
    Check,
    Ctx,
    MissingLearnerError,
    Scenario,
    check_config,
    execute_task,
)
from navbot.extras import require
from navbot.io import atomic_write_bytes, atomic_write_json
from navbot.progress import Progress

__all__ = ["CURVE", "CurveKind", "run_scenario", "CSV_FIELDS", "read_curve_csv", "versions"]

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
CURVE_METRICS = {
    "final_mean_steps",
    "level_at_steps",
    "auc_mean_steps",
    "steps_to_level",
    "final_success",
    "final_episode_length",
    "recovery_episodes",
    "drift_ratio",
    "drift_limit_ratio",
    "drift_excess",
    "optimum_ratio",
}


class _Reporter:
    """Duck-typed ``Progress`` for ``train_run``: reports the fraction of the task done."""

    def __init__(self, report: Callable[[float], None], steps: int | None, episodes: int | None):
        self.report, self.steps, self.episodes = report, steps, episodes

    def update(self, done: int, force: bool = False, **fields) -> None:
        f = done / self.steps if self.steps else 0.0
        if self.episodes:
            f = max(f, int(fields.get("episodes", 0)) / self.episodes)
        self.report(min(f, 1.0))


class CurveKind:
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

    # -- metrics, references, plots ------------------------------------------------------
    def finalize(
        self, scenario: Scenario, run_dir: Path, records: list[dict], make_plots: bool = True
    ) -> dict:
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


def _change_points(spec: dict, n_episodes: int) -> list[int]:
    s = spec["schedule"]
    if s["kind"] != "reversal":
        return []
    return list(range(s["every"], n_episodes, s["every"]))


def curve_metrics(spec: dict, runs: list[list[dict]], base, refs: dict) -> dict:
    """Per-seed metrics of one learner's curves, aggregated over seeds (median, min, max)."""
    per_seed: dict[str, list] = {k: [] for k in CURVE_METRICS}
    recov_by_cp: dict[int, list] = {}
    for i, rows in enumerate(runs):
        frac = spec["final_fraction"]
        per_seed["final_mean_steps"].append(M.final_level(rows, frac))
        per_seed["auc_mean_steps"].append(M.area_under_curve(rows))
        at = spec.get("level_at_steps")
        if at is not None:  # the level at a common budget: learners compared at equal steps
            upto = [r for r in rows if r["learning_steps"] <= at]
            reached = rows[-1]["learning_steps"] >= at
            per_seed["level_at_steps"].append(M.final_level(upto, frac) if reached else None)
        per_seed["steps_to_level"].append(M.steps_to_level(rows, spec["level"]))
        per_seed["final_success"].append(M.final_level(rows, frac, y="success"))
        tail = [r for r in rows if r["learning_steps"] >= rows[-1]["learning_steps"] * (1 - frac)]
        ep = tail[-1]["episodes"] - tail[0]["episodes"]
        per_seed["final_episode_length"].append(
            (tail[-1]["learning_steps"] - tail[0]["learning_steps"]) / ep if ep > 0 else None
        )
        opt = refs.get("optimum", {}).get("mean_at_a0")
        per_seed["optimum_ratio"].append(per_seed["final_mean_steps"][-1] / opt if opt else None)
        cps = _change_points(spec, rows[-1]["episodes"])
        if cps:
            rec = M.recovery_after_changes(rows, cps)
            for r in rec:
                recov_by_cp.setdefault(r["episode"], []).append(r)
            vals = [r["recovery_episodes"] for r in rec]
            per_seed["recovery_episodes"].append(
                None if (not vals or any(v is None for v in vals)) else max(vals)
            )
        if base:
            seeds = sorted(base)
            b = base[seeds[i]] if i < len(seeds) else None
            ratio = M.drift_ratio(rows, b, spec["drift_from_episode"]) if b else None
            per_seed["drift_ratio"].append(ratio)
            # the loss the physical limit itself has under this seed's drift: the optimum
            # at A_t, time-averaged the same way, over the optimum at A0
            opt = refs.get("optimum")
            if opt and ratio is not None:
                amps = refs["amplitudes"]
                limit = [
                    dict(r, mean_steps=float(np.interp(abs(r["amplitude"]), amps, opt["mean"])))
                    for r in rows
                ]
                flat = [dict(r, mean_steps=opt["mean_at_a0"]) for r in rows]
                lr = M.drift_ratio(limit, flat, spec["drift_from_episode"])
                per_seed["drift_limit_ratio"].append(lr)
                per_seed["drift_excess"].append(ratio / lr)
    out = {k: M.aggregate(v) for k, v in per_seed.items() if v}
    out["per_seed"] = {k: v for k, v in per_seed.items() if v}
    if recov_by_cp:
        out["recovery"] = [
            {
                "episode": cp,
                "recovery_episodes": M.aggregate([r["recovery_episodes"] for r in rs]),
                "level_before": M.aggregate([r["level_before"] for r in rs]),
                "worst_after": M.aggregate([r["worst_after"] for r in rs]),
                "resolution_episodes": max((r["resolution_episodes"] or 0) for r in rs),
            }
            for cp, rs in sorted(recov_by_cp.items())
        ]
    out["learning_steps"] = M.aggregate([r[-1]["learning_steps"] for r in runs])
    out["episodes"] = M.aggregate([r[-1]["episodes"] for r in runs])
    return out


def reference_amplitudes(spec: dict) -> list[float]:
    s = spec["schedule"]
    if spec["optimum"]["amplitudes"]:
        return sorted(spec["optimum"]["amplitudes"])
    a0 = abs(float(s.get("a0", 1.0)))
    if s["kind"] == "drift":
        return [a0 * (1 + s["depth"] * f) for f in (-1.0, -0.5, 0.0, 0.5, 1.0)]
    return [a0]  # reversal: the action set is symmetric, the optimum at -A is that at A


def references(spec: dict) -> dict:
    """The optimum (value iteration, cached) and the velocity heuristic, at each reference
    amplitude; empty for worlds without them."""
    from navbot.evaluation import evaluate_policy
    from navbot.worlds import make_world, velocity_heuristic

    if spec["world"] not in ("mountain-car",):
        return {}
    amps = reference_amplitudes(spec)
    a0 = abs(float(spec["schedule"].get("a0", 1.0)))
    out: dict = {"amplitudes": amps}
    heur = []
    for a in amps:
        w = make_world(spec["world"], **{**spec["world_options"], "amplitude": a})
        heur.append(
            evaluate_policy(
                w, velocity_heuristic(w), n_grid=spec["eval_grid"], cap=spec["eval_cap"]
            ).mean
        )
    out["heuristic"] = {"name": "velocity heuristic", "mean": heur}
    out["heuristic"]["mean_at_a0"] = float(np.interp(a0, amps, heur))
    if spec["optimum"]["enabled"]:
        from navbot.optimum import optimum_for

        g = spec["optimum"]["grid"]
        means = []
        for a in amps:
            w = make_world(spec["world"], **{**spec["world_options"], "amplitude": a})
            summary, _ = optimum_for(
                w, np.arange(3), shape=(g, g), n_grid=spec["eval_grid"], cap=spec["eval_cap"]
            )
            means.append(float(summary["mean"]))
        out["optimum"] = {"grid": g, "mean": means, "mean_at_a0": float(np.interp(a0, amps, means))}
    return out


# -- plots ----------------------------------------------------------------------------------
def _on_grid(runs: list[list[dict]], xs: np.ndarray, y: str = "mean_steps") -> np.ndarray:
    return np.array(
        [np.interp(xs, [r["learning_steps"] for r in rows], [r[y] for r in rows]) for rows in runs]
    )


def plot_run(scenario: Scenario, run_dir: Path, curves: dict, refs: dict) -> list[str]:
    """``curves.png`` (median and min-max over seeds vs learning steps, optimum, heuristic);
    ``recovery.png`` for reversals (greedy steps vs episodes after each reversal)."""
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = scenario.spec
    drift = spec["schedule"]["kind"] == "drift"
    made = []
    if not curves:
        return made
    fig, axes = plt.subplots(
        1,
        2 if drift else 1,
        figsize=(13 if drift else 9, 5.5),
        squeeze=False,
        gridspec_kw={"width_ratios": [3, 1]} if drift else None,
    )
    ax = axes[0][0]
    end = 0
    first_runs = None
    for run, by_seed in curves.items():
        runs = [by_seed[s] for s in sorted(by_seed)]
        first_runs = first_runs or runs
        end = max(end, min(r[-1]["learning_steps"] for r in runs))
        xs = np.linspace(0, min(r[-1]["learning_steps"] for r in runs), 1500)
        ys = _on_grid(runs, xs)
        ls = "--" if "@" in run else "-"
        (line,) = ax.plot(
            xs, np.median(ys, axis=0), ls=ls, lw=1.3, label=f"{run} (median of {len(runs)})"
        )
        if len(runs) > 1:
            ax.fill_between(xs, ys.min(axis=0), ys.max(axis=0), alpha=0.15, color=line.get_color())
    amps = refs.get("amplitudes")
    if drift and amps and first_runs:
        xs = np.linspace(0, end, 1500)
        from navbot.schedules import schedule_from_dict

        sched = schedule_from_dict(spec["schedule"])
        ep_t = _on_grid(first_runs[:1], xs, y="episodes")[0]
        a_t = np.abs([sched.amplitude(int(e)) for e in ep_t])
        if "optimum" in refs:
            ax.plot(
                xs,
                np.interp(a_t, amps, refs["optimum"]["mean"]),
                "k-",
                lw=0.8,
                label="optimum at A_t (seed 0's schedule)",
            )
        ax.plot(
            xs,
            np.interp(a_t, amps, refs["heuristic"]["mean"]),
            color="gray",
            ls=":",
            lw=0.8,
            label="velocity heuristic at A_t",
        )
        side = axes[0][1]
        if "optimum" in refs:
            side.plot(
                amps,
                refs["optimum"]["mean"],
                "ko-",
                label=f"optimum ({refs['optimum']['grid']}² grid)",
            )
        side.plot(amps, refs["heuristic"]["mean"], "s:", color="gray", label="velocity heuristic")
        side.set_xlabel("engine amplitude A")
        side.set_ylabel("greedy mean steps")
        side.set_title("how the limit moves with A")
        side.grid(alpha=0.3)
        side.legend(fontsize=8)
    elif amps:
        if "optimum" in refs:
            ax.axhline(
                refs["optimum"]["mean_at_a0"],
                color="k",
                ls="--",
                lw=1,
                label=f"optimum {refs['optimum']['mean_at_a0']:.1f}",
            )
        ax.axhline(
            refs["heuristic"]["mean_at_a0"],
            color="gray",
            ls=":",
            lw=1,
            label=f"velocity heuristic {refs['heuristic']['mean_at_a0']:.1f}",
        )
    if spec["schedule"]["kind"] == "reversal" and first_runs:
        rows0 = first_runs[0]
        for k, cp in enumerate(_change_points(spec, rows0[-1]["episodes"])):
            x = np.interp(cp, [r["episodes"] for r in rows0], [r["learning_steps"] for r in rows0])
            ax.axvline(x, color="r", lw=0.6, alpha=0.5, label="engine reversed" if k == 0 else None)
    ax.set_xlabel("learning steps")
    ax.set_ylabel(f"greedy mean steps ({spec['eval_grid']}² starts, cap {spec['eval_cap']})")
    ax.set_yscale("log")
    ax.set_title(
        f"{scenario.name}" + (" (quick)" if scenario.quick else "") + ": median, min-max over seeds"
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(run_dir / "curves.png", dpi=110)
    plt.close(fig)
    made.append("curves.png")
    if spec["schedule"]["kind"] == "reversal" and spec["dense_eval"]:
        every = spec["schedule"]["every"]
        after = spec["dense_eval"]["after"]
        fig, ax = plt.subplots(figsize=(9, 5))
        for run, by_seed in curves.items():
            for k, cp in enumerate(
                _change_points(spec, min(r[-1]["episodes"] for r in by_seed.values()))[:4]
            ):  # the first four reversals: enough to read, cheap to draw
                xs = np.arange(-2 * spec["dense_eval"]["every"], after + 1)
                ys = []
                for rows in by_seed.values():
                    sel = [r for r in rows if cp - every // 2 < r["episodes"] <= cp + after]
                    ys.append(
                        np.interp(
                            xs + cp, [r["episodes"] for r in sel], [r["mean_steps"] for r in sel]
                        )
                    )
                ax.plot(xs, np.median(ys, axis=0), label=f"{run}, reversal {k + 1} (episode {cp})")
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel("learning episodes after the reversal")
        ax.set_ylabel("greedy mean steps (median over seeds)")
        ax.set_yscale("log")
        ax.set_title(
            f"{scenario.name}: recovery after each reversal "
            f"(eval every {spec['dense_eval']['every']} episodes)"
        )
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(run_dir / "recovery.png", dpi=110)
        plt.close(fig)
        made.append("recovery.png")
    return made


CURVE = CurveKind()


# -- the generic harness -------------------------------------------------------------------
def default_run_dir(scenario: Scenario, root: str | Path = "runs") -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{scenario.name}{'-quick' if scenario.quick else ''}-{stamp}"


def metric_value(results: dict, label: str, metric: str) -> float | None:
    m = results.get("metrics", {}).get(label, {}).get(metric)
    return None if m is None else m.get("median")


def evaluate_check(
    check: Check, results: dict, other: Callable[[str], dict | None] | None = None
) -> dict:
    """Evaluate one bound on a run's results; None values rank as +inf (never reached)."""
    lhs = metric_value(results, check.label, check.metric)
    if check.label not in results.get("metrics", {}):
        return {
            "check": check.describe(),
            "value": None,
            "bound": None,
            "ok": None,
            "why": f"no finished run of {check.label!r}",
        }
    if check.ref_label is None:
        rhs = check.bound
    else:
        src = (
            results
            if check.ref_scenario is None
            else (other(check.ref_scenario) if other else None)
        )
        if src is None:
            return {
                "check": check.describe(),
                "value": lhs,
                "bound": None,
                "ok": None,
                "why": f"no run of scenario {check.ref_scenario!r} found",
            }
        if check.ref_label not in src.get("metrics", {}):
            return {
                "check": check.describe(),
                "value": lhs,
                "bound": None,
                "ok": None,
                "why": f"no finished run of {check.ref_label!r}",
            }
        ref = metric_value(src, check.ref_label, check.metric)
        rhs = None if ref is None else ref * check.factor
    lv = math.inf if lhs is None else lhs
    rv = math.inf if rhs is None else rhs
    ok = lv < rv if check.op == "below" else lv > rv
    if lhs is None and rhs is None:
        ok = False
    return {"check": check.describe(), "value": lhs, "bound": rhs, "ok": bool(ok)}


def _resumable(run_dir: Path, scenario: Scenario, tasks: list[tuple[str, dict]]) -> list[dict]:
    """Finished runs of an earlier attempt in ``run_dir`` that match a task of this one."""
    path = run_dir / "summary.json"
    if not path.exists():
        return []
    try:
        prev = json.loads(path.read_text())
    except json.JSONDecodeError:
        return []
    by_id = dict(tasks)
    prev_spec = prev.get("scenario", {}).get("spec", {})
    # seeds may differ; a key added to the spec since (None = its old behaviour) may too
    cur_spec = scenario.spec
    same_setup = (
        bool(prev_spec)
        and all(
            prev_spec.get(k) == v
            for k, v in cur_spec.items()
            if k != "seeds" and not (k not in prev_spec and v is None)
        )
        and not (set(prev_spec) - set(cur_spec))
    )
    kept = []
    for rec in prev.get("runs", []):
        task = by_id.get(rec.get("task"))
        if task is None or not rec.get("ok") or not (run_dir / rec.get("csv", "")).is_file():
            continue
        if rec.get("task_spec", task) != task or ("task_spec" not in rec and not same_setup):
            continue
        kept.append(rec)
    # a CSV on disk without its record (e.g. the run was stopped before writing it, or it
    # belonged to a run with fewer seeds): the CSV is the result, if the setup is the same
    have = {r["task"] for r in kept}
    for tid, task in tasks:
        csv_path = run_dir / "curves" / f"{tid}.csv"
        if tid in have or not same_setup or not csv_path.is_file():
            continue
        rows = read_curve_csv(csv_path)
        kept.append(
            {
                "task": tid,
                "run": task["run"],
                "label": task["label"],
                "seed": task["seed"],
                "ok": True,
                "attempts": None,
                "task_spec": task,
                "csv": f"curves/{tid}.csv",
                "final_mean_steps": rows[-1]["mean_steps"],
                "learning_steps": rows[-1]["learning_steps"],
                "episodes": rows[-1]["episodes"],
                "wall_seconds": None,
                "cpu_seconds": None,
                "recovered_from_csv": True,
            }
        )
    return kept


def run_scenario(
    scenario: Scenario,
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

    With ``resume``, runs already finished in ``out`` (same task, CSV on disk) are kept and
    only the others run, so a long experiment can be completed in pieces. ``report_only``
    (implies ``resume``) runs nothing: metrics, plots and claims from the runs on disk; the
    status is then "partial" if some runs are missing.
    """
    resume = resume or report_only
    from navbot.experiments.backends import make_backend
    from navbot.experiments.scenario import get_kind

    stream = stream or sys.stderr
    kind = get_kind(scenario.kind)
    if make_plots:  # fail before the runs, not after them
        require("matplotlib", "the run's plots")
    run_dir = Path(out) if out is not None else default_run_dir(scenario)
    (run_dir / "curves").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(scenario.path, run_dir / "scenario.toml")
    tasks = kind.tasks(scenario)
    kept = _resumable(run_dir, scenario, tasks) if resume else []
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
    fractions = {tid: 0.0 for tid, _ in tasks}
    progress = Progress(
        1000 * len(tasks), label=scenario.name, stream=stream, enabled=show_progress
    )
    done = 0

    def on_progress(task_id: str, f: float) -> None:
        fractions[task_id] = f
        progress.update(int(1000 * sum(fractions.values())), runs=f"{done}/{len(tasks)}")

    with make_backend(backend, execute_task, workers=workers, retries=retries) as be:
        for tid, task in tasks:
            be.submit(tid, task)
        for res in be.results(on_progress=on_progress):
            done += 1
            fractions[res.task_id] = 1.0
            rec = {
                "task": res.task_id,
                "run": res.task.get("run", res.task_id),
                "label": res.task.get("label"),
                "seed": res.task.get("seed"),
                "ok": res.ok,
                "attempts": res.attempts,
                "task_spec": res.task,
            }
            if res.ok:
                rows = res.value.pop("rows", None)
                if rows is not None:
                    rec["csv"] = f"curves/{res.task_id}.csv"
                    atomic_write_bytes(run_dir / rec["csv"], curve_csv_bytes(rows))
                    rec["final_mean_steps"] = rows[-1]["mean_steps"]
                    rec["learning_steps"] = rows[-1]["learning_steps"]
                    rec["episodes"] = rows[-1]["episodes"]
                    del rows
                rec.update(res.value)
            else:
                rec["error"] = res.error
                print(
                    f"\n{scenario.name}: task {res.task_id} failed after "
                    f"{res.attempts} attempt(s):\n{res.error}",
                    file=stream,
                )
            summary["runs"].append(rec)
            atomic_write_json(run_dir / "summary.json", summary)
            progress.update(
                int(1000 * sum(fractions.values())), force=True, runs=f"{done}/{len(tasks)}"
            )
    progress.close(runs=f"{done}/{len(tasks)}")
    summary["runs"].sort(key=lambda r: r["task"])
    summary["wall_seconds"] = time.perf_counter() - t0
    summary.update(kind.finalize(scenario, run_dir, summary["runs"], make_plots=make_plots))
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
