"""The arena experiment: bots learn online through one shared NavBrain; greedy evaluations.

Training is one continuous game: ``n_bots`` bots tick one brain every control step
(``act_batch`` / ``reward_batch``; a reached goal is ``terminal``, a goal that timed out or
became unreachable is ``truncated`` with its ``final_obs``). Learning budgets are in
simulated game minutes (wall clock of the game, not summed over bots).

Every ``eval_every`` game minutes (and at 0) the frozen greedy policy is measured on a
fixed set of ``eval_goals`` (start, goal) pairs drawn once per seed, each start a
teleport, in a fresh arena built from the training arena's current layout (after a change,
the changed one). The same pairs are driven by the A*+steering baseline and by the
straight-at-the-goal reference. Per evaluation:

- ``success``: fraction of goals reached within 3x their lower bound (the goal timeout);
- ``efficiency``: median of time-to-goal / lower bound over the reached goals;
- ``collisions_per_min``: new wall contacts per bot per simulated minute;
- ``shielded`` (with ``shield``): the share of the evaluation's decisions the shield
  overrode (``train_shielded``: of all training decisions so far).

A floor (``floor_success``, ``floor_efficiency``) is met by an evaluation when both hold.
``minutes_to_floor`` is the first evaluation time that meets it; after a change at
``change.at_minutes``, ``recovery_goals`` is the number of training goals finished between
the change and the first evaluation that meets the floor again (0 when none dropped
below it).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from navbot.config import config_from_dict
from navbot.experiments.arena_eval import (
    TERRAIN_CHANGES,
    apply_change,
    check_change,
    eval_pairs,
    evaluate,
    goal_metrics,
    random_policy,
    shielded_share,
)
from navbot.worlds.arena import Arena, ArenaConfig

__all__ = ["ROW_FIELDS", "ArenaRun", "ratio", "rows_csv", "run_seeds", "summarize", "train_arena"]

ROW_FIELDS = (
    "minutes",
    "mean_time",
    "astar_mean_time",
    "tuned_mean_time",
    "train_goals",
    "train_success",
    "train_collisions_per_min",
    "success",
    "efficiency",
    "collisions_per_min",
    "astar_success",
    "astar_efficiency",
    "astar_collisions_per_min",
    "items",
    "shielded",
    "train_shielded",
)


@dataclass
class ArenaRun:
    world: dict = field(default_factory=dict)
    """ArenaConfig fields of the training arena (layout, n_bots, route_hint, ...)"""
    learner: str = "case-based"
    """learner registry name for the shared brain"""
    learner_config: dict = field(default_factory=dict)
    """the learner's config fields"""
    minutes: float = 30.0
    """learning budget in simulated game minutes"""
    eval_every: float = 5.0
    """game minutes between greedy evaluations"""
    eval_goals: int = 40
    """(start, goal) pairs per evaluation"""
    eval_bots: int = 8
    """bots driven in parallel during an evaluation (they do not collide)"""
    change: dict | None = None
    """a mid-run change: {at_minutes, kind = door|move|surface|engine|current, name, open |
    center | surface | factor | velocity}"""
    floor_success: float = 0.95
    """the success floor"""
    floor_efficiency: float = 1.5
    """the efficiency floor"""
    baselines: bool = True
    """also evaluate A*+steering and the straight-line reference on the same pairs"""
    tuned_baseline: bool = False
    """also evaluate A*+steering re-tuned on each phase's pairs (its best case; costs a
    grid of evaluations per phase)"""
    traces: bool = True
    """keep the paths of the final evaluation (learner and A*+steering) for trace plots"""
    after_every: float | None = None
    """game minutes between the 10 evaluations after a change (None: eval_every / 5)"""

    def __post_init__(self) -> None:
        for name in ("minutes", "eval_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < v < math.inf):
                raise ValueError(f"arena run {name} must be a finite number > 0, got {v!r}")
        for name in ("eval_goals", "eval_bots"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"arena run {name} must be an integer >= 1, got {v!r}")
        if not isinstance(self.world, dict):
            raise ValueError(f"arena run world must be a table of arena options, got {self.world}")
        config_from_dict(ArenaConfig, self.world, "arena run world")
        if self.change is not None:
            check_change(self.change)


def _schedule(run: ArenaRun, total: int, steps_per_min: int) -> tuple[set[int], int | None]:
    """(the control steps that evaluate, the step of the change or None)."""
    eval_steps = {0, total}
    k = 1
    while k * run.eval_every * steps_per_min < total:
        eval_steps.add(int(round(k * run.eval_every * steps_per_min)))
        k += 1
    change_step = None
    if run.change is not None:
        change_step = int(round(run.change["at_minutes"] * steps_per_min))
        if change_step >= total:
            raise ValueError(
                f"arena change at {run.change['at_minutes']} min lies beyond the "
                f"{run.minutes} min budget"
            )
        # one evaluation right after the change, then dense ones to count goals to recovery
        eval_steps.add(change_step + 1)
        gap = run.after_every if run.after_every else run.eval_every / 5
        for j in range(1, 11):
            s = change_step + int(round(j * gap * steps_per_min))
            if s < total:
                eval_steps.add(s)
    return eval_steps, change_step


def run_seeds(seed: int) -> tuple[int, int, int]:
    """A run seed's (world, brain, evaluation) seeds; fixed policies compared with a run
    (``arena_fixed``) take the same world and evaluation pairs from them."""
    ss = np.random.SeedSequence(int(seed)).generate_state(3)
    world_seed, brain_seed, eval_seed = (int(x) for x in ss)
    return world_seed, brain_seed, eval_seed


def train_arena(run: ArenaRun, seed: int, report: Callable[[float], None] | None = None) -> dict:
    """One seed of the arena experiment; returns ``{"rows", "baselines", "summary"}``."""
    from navbot.brain import NavBrain

    world_seed, brain_seed, eval_seed = run_seeds(seed)
    world = Arena(dict(run.world), seed=world_seed)
    brain = NavBrain(
        world.observation_space,
        world.action_space,
        {"learner": run.learner, "learner_config": dict(run.learner_config)},
        seed=brain_seed % (2**31),
    )
    n = len(world.bots)
    ids = list(range(n))
    steps_per_min = int(round(60.0 / world.decision_dt))
    total = int(round(run.minutes * steps_per_min))
    eval_steps, change_step = _schedule(run, total, steps_per_min)
    pairs = eval_pairs(world, run.eval_goals, eval_seed)
    baselines: dict[str, dict] = {}
    rows: list[dict] = []

    def greedy(obs):
        return brain.act_batch(obs, explore=False)

    terrain_change = run.change is not None and run.change["kind"] in TERRAIN_CHANGES
    traces: dict[str, list] = {}

    def do_eval(step: int) -> None:
        phase = "after" if change_step is not None and step > change_step else "before"
        if phase == "after" and not terrain_change:  # a layout change: new reachable pairs
            epairs = eval_pairs(world, run.eval_goals, eval_seed + 1)
        else:
            epairs = pairs
        last = step == total and run.traces
        res = evaluate(
            run.world, world.layout, epairs, greedy, run.eval_bots, eval_seed, trace=last
        )
        if last:
            traces["layout"] = copy.deepcopy(world.layout)
            traces["learner"] = res.pop("traces")
            traces["astar"] = evaluate(
                run.world, world.layout, epairs, "astar", run.eval_bots, eval_seed, trace=True
            )["traces"]
        if run.baselines and phase not in baselines:
            baselines[phase] = _baselines(run, world.layout, epairs, eval_seed)
        done = [r for r in world.records]
        recent = [r for r in done if r["start"] >= world.time - 60.0] or done
        tm = goal_metrics(recent, world.config.timeout_factor)
        base = baselines.get(phase, {}).get("astar", {})
        rows.append(
            {
                "minutes": round(step / steps_per_min, 4),
                "train_goals": len(done),
                "train_success": tm["success"],
                "train_collisions_per_min": tm["collisions_per_min"],
                "success": res["success"],
                "efficiency": res["efficiency"],
                "collisions_per_min": res["collisions_per_min"],
                "astar_success": base.get("success"),
                "astar_efficiency": base.get("efficiency"),
                "astar_collisions_per_min": base.get("collisions_per_min"),
                "mean_time": res["mean_time"],
                "astar_mean_time": base.get("mean_time"),
                "tuned_mean_time": baselines.get(phase, {}).get("astar_tuned", {}).get("mean_time"),
                "items": int(_items(brain.stats())),
                "shielded": res["shielded"],
                "train_shielded": shielded_share(world.shield_stats),
            }
        )

    obs = world.observe()
    for step in range(total + 1):
        if step in eval_steps:
            do_eval(step)
            if report is not None:
                report(step / max(total, 1))
        if step == total:
            break
        if change_step is not None and step == change_step:
            apply_change(world, run.change)
        acts = brain.act_batch(obs, agent_ids=ids)
        obs, rew, term, trunc, info = world.step(acts)
        brain.reward_batch(
            rew, terminal=term, truncated=trunc & ~term, agent_ids=ids, final_obs=info["final_obs"]
        )
    summary = summarize(rows, run, change_step / steps_per_min if change_step else None)
    summary["learner_stats"] = {
        k: v for k, v in brain.stats().items() if isinstance(v, int | float | str)
    }
    return {"rows": rows, "baselines": baselines, "summary": summary, "traces": traces}


def _meets(row: dict, run: ArenaRun) -> bool:
    s, e = row["success"], row["efficiency"]
    return s is not None and e is not None and s >= run.floor_success and e <= run.floor_efficiency


def summarize(rows: list[dict], run: ArenaRun, change_minutes: float | None) -> dict:
    """Final levels, minutes to the floor and, after a change, training goals to recover."""
    final = rows[-1]
    out = {
        "final_success": final["success"],
        "final_efficiency": final["efficiency"],
        "final_collisions_per_min": final["collisions_per_min"],
        "minutes_to_floor": next((r["minutes"] for r in rows if _meets(r, run)), None),
        "astar_success": final["astar_success"],
        "astar_efficiency": final["astar_efficiency"],
        "astar_collisions_per_min": final["astar_collisions_per_min"],
        "final_mean_time": final.get("mean_time"),
        "time_ratio": ratio(final.get("mean_time"), final.get("astar_mean_time")),
        "tuned_time_ratio": ratio(final.get("mean_time"), final.get("tuned_mean_time")),
    }
    if final.get("shielded") is not None:  # the shield's share of the final evaluation
        out["shielded"] = final["shielded"]
    if change_minutes is not None:
        before = [r for r in rows if r["minutes"] <= change_minutes]
        after = [r for r in rows if r["minutes"] > change_minutes]
        at_change = before[-1] if before else None
        hit = next((r for r in after if _meets(r, run)), None)
        out["floor_before_change"] = bool(at_change and _meets(at_change, run))
        out["dropped_after_change"] = bool(after and not _meets(after[0], run))
        if hit is None:
            out["recovery_goals"] = None
            out["recovery_minutes"] = None
        else:
            g0 = at_change["train_goals"] if at_change else 0
            out["recovery_goals"] = 0 if hit is after[0] else hit["train_goals"] - g0
            out["recovery_minutes"] = round(hit["minutes"] - change_minutes, 4)
        out["success_after_change"] = after[0]["success"] if after else None
        # back at the pre-change level: success within 5 points, efficiency within 10 %
        lvl = next((r for r in after if at_change and _at_level(r, at_change)), None)
        if lvl is None or at_change is None:
            out["recovery_goals_level"] = None
        else:
            out["recovery_goals_level"] = (
                0 if lvl is after[0] else lvl["train_goals"] - at_change["train_goals"]
            )
    return out


def _at_level(row: dict, ref: dict) -> bool:
    s, e, s0, e0 = row["success"], row["efficiency"], ref["success"], ref["efficiency"]
    if s is None or s0 is None:
        return False
    if e0 is None:
        return s >= s0 - 0.05
    return s >= s0 - 0.05 and e is not None and e <= e0 * 1.1


def ratio(a, b):
    """a / b, or None when either is missing (or b is 0)."""
    return None if a is None or not b else a / b


def _baselines(run: ArenaRun, layout: dict, pairs: list, seed: int) -> dict:
    """A*+steering with fixed gains (and re-tuned on these pairs), waypoint chasing, random,
    each in an evaluation arena of the learner's ``seed`` (as ``arena_fixed`` drives them)."""
    out = {
        "astar": evaluate(run.world, layout, pairs, "astar", run.eval_bots, seed),
        "straight": evaluate(run.world, layout, pairs, "straight", run.eval_bots, seed),
        "random": evaluate(run.world, layout, pairs, random_policy(seed), run.eval_bots, seed),
    }
    if run.tuned_baseline:
        from navbot.planning.tuning import grid_for, tune

        def score(gains: dict) -> dict:
            return evaluate(run.world, layout, pairs, "astar", run.eval_bots, seed, steering=gains)

        gains, best, _ = tune(score, grid_for(run.world.get("body", "disc")))
        out["astar_tuned"] = {**best, "gains": gains}
    return out


def _items(stats: dict) -> int:
    return int(stats.get("items", stats.get("cases", 0)) or 0)


def rows_csv(rows: list[dict]) -> bytes:
    """One seed's evaluation rows as CSV (the ``ROW_FIELDS`` columns; None is empty)."""
    import csv
    import io

    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=list(ROW_FIELDS), lineterminator="\n")
    wr.writeheader()
    for r in rows:
        wr.writerow({k: ("" if r.get(k) is None else r[k]) for k in ROW_FIELDS})
    return buf.getvalue().encode()
