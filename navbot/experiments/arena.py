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
- ``collisions_per_min``: new wall contacts per bot per simulated minute.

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

from navbot.experiments.harness import ok_records_by_label
from navbot.experiments.kinds import RunKind
from navbot.learners.base import config_from_dict
from navbot.worlds.arena import Arena, ArenaConfig
from navbot.worlds.arena_layouts import clearance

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
            _check_change(self.change)


def _check_change(ch: dict) -> None:
    if not isinstance(ch, dict):
        raise ValueError(f"arena change must be a table, got {ch!r}")
    allowed = {"at_minutes", "kind", "name", "open", "center", "surface", "factor", "velocity"}
    unknown = sorted(set(ch) - allowed)
    if unknown:
        raise ValueError(f"arena change: unknown key(s) {unknown}; expected {sorted(allowed)}")
    at = ch.get("at_minutes")
    if isinstance(at, bool) or not isinstance(at, int | float) or not at > 0:
        raise ValueError(f"arena change at_minutes must be a number > 0, got {at!r}")
    kinds = ("door", "move", "surface", "engine", "current")
    if ch.get("kind") not in kinds:
        raise ValueError(f"arena change kind must be one of {list(kinds)}, got {ch.get('kind')!r}")
    named = ch["kind"] in ("door", "move", "current")
    if (named or "name" in ch) and not isinstance(ch.get("name"), str):
        raise ValueError(f"arena change name must be a string, got {ch.get('name')!r}")
    if ch["kind"] == "move" and "center" not in ch:
        raise ValueError("arena change kind 'move' needs center = [x, y]")
    if ch["kind"] == "surface" and not isinstance(ch.get("surface"), str):
        raise ValueError("arena change kind 'surface' needs surface = \"ice\" (or ground, mud)")
    f = ch.get("factor")
    if ch["kind"] == "engine" and (isinstance(f, bool) or not isinstance(f, int | float)):
        raise ValueError(f"arena change kind 'engine' needs factor = a number, got {f!r}")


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


def apply_change(world: Arena, ch: dict) -> None:
    kind = ch["kind"]
    if kind == "door":
        world.set_door(ch["name"], bool(ch.get("open", False)))
    elif kind == "move":
        world.move_obstacle(ch["name"], ch["center"])
    elif kind == "surface":
        world.set_surface(ch["surface"], ch.get("name"))
    elif kind == "engine":
        world.set_engine(ch["factor"])
    else:
        world.set_current(ch["name"], ch.get("velocity"))


def eval_pairs(world: Arena, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` (start, goal) pairs: free starts, reachable goals ``goal_min_dist`` away."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xA7E]))
    c = world.config
    out = []
    for _ in range(100 * n):
        if len(out) == n:
            break
        s = rng.uniform([0, 0], [world.width, world.height])
        g = rng.uniform([0, 0], [world.width, world.height])
        if clearance(world.layout, s[None])[0] < c.bot_radius + 0.2:
            continue
        cs, cg = world.grid.cell_of(s), world.grid.cell_of(g)
        if world.grid.blocked[cs] or world.grid.blocked[cg]:
            continue
        if world._labels[cs] != world._labels[cg] or np.hypot(*(g - s)) < c.goal_min_dist:
            continue
        out.append((s, g))
    if len(out) < n:
        raise ValueError(f"could not draw {n} evaluation pairs in this layout")
    return out


def goal_metrics(records: list[dict], timeout_factor: float = 3.0) -> dict:
    """success, efficiency (median over reached), collisions per bot-minute and mean time to
    goal (s; a goal not reached counts with the time it was given up at) of records."""
    if not records:
        return {
            "success": None,
            "efficiency": None,
            "collisions_per_min": None,
            "mean_time": None,
            "goals": 0,
        }
    ok = [
        r for r in records if r["reached"] and r["time"] <= timeout_factor * r["lower_bound"] + 1e-9
    ]
    minutes = sum(r["time"] for r in records) / 60.0
    eff = [r["time"] / r["lower_bound"] for r in ok if r["lower_bound"] > 0]
    return {
        "success": len(ok) / len(records),
        "efficiency": float(np.median(eff)) if eff else None,
        "collisions_per_min": sum(r["collisions"] for r in records) / max(minutes, 1e-9),
        "mean_time": float(np.mean([r["time"] for r in records])),
        "goals": len(records),
    }


def evaluate(
    world_cfg: dict,
    layout: dict,
    pairs: list,
    policy: str | Callable,
    n_bots: int = 8,
    seed: int = 0,
    steering: dict | None = None,
    trace: bool = False,
) -> dict:
    """Drive ``pairs`` in a fresh arena with ``policy``: "astar" (with ``steering`` gains),
    "straight" (waypoint chasing with the route hint), or a batch function
    ``obs -> actions``; returns ``goal_metrics`` of the pairs (``trace``: plus the paths
    of each bot's first pair under ``"traces"``)."""
    from navbot.planning.steering import AStarSteering, SteeringConfig, straight_line_actions

    cfg = {**world_cfg, "layout": copy.deepcopy(layout), "n_bots": min(n_bots, len(pairs))}
    cfg["spawn"] = [p[0].tolist() for p in pairs[: cfg["n_bots"]]]
    cfg["goal_mode"] = "random"
    cfg["player"] = False
    world = Arena(cfg, seed=seed)
    queue = list(pairs)
    for i in range(len(world.bots)):
        s, g = queue.pop(0)
        world.place(i, s, g)
    world.records.clear()
    world.goal_provider = lambda i, w: queue.pop(0) if queue else None
    ctl = AStarSteering(world, SteeringConfig(**(steering or {}))) if policy == "astar" else None
    obs = world.observe()
    paths = [[p.tolist()] for p in world.positions()] if trace else None
    first: list = [b.goal_id for b in world.bots]
    goal_ids = list(first)
    longest = max(world.lower_bound(s, g) for s, g in pairs)
    cap = int(
        (len(pairs) / len(world.bots) + 2)
        * (world.config.timeout_factor * longest + 1)
        / world.control_dt
    )
    for _ in range(cap):
        if all(b.idle for b in world.bots):
            break
        if ctl is not None:
            acts = ctl.actions()
        elif policy == "straight":
            acts = straight_line_actions(world)
        else:
            acts = policy(obs)
        obs, _, _, _, info = world.step(acts)
        if paths is not None:
            ended = {e["bot"] for e in info["events"] if e["goal_id"] == first[e["bot"]]}
            for i, p in enumerate(world.positions()):
                if i in ended:  # its position may already be the next pair's start
                    first[i] = None
                elif first[i] is not None:
                    paths[i].append([round(float(p[0]), 3), round(float(p[1]), 3)])
    out = goal_metrics(world.records, world.config.timeout_factor)
    if paths is not None:
        done = {(r["bot"], r["goal_id"]): r["reached"] for r in world.records}
        first = goal_ids
        out["traces"] = [
            {
                "start": pairs[i][0].tolist(),
                "goal": pairs[i][1].tolist(),
                "path": paths[i],
                "reached": bool(done.get((i, first[i]), False)),
            }
            for i in range(len(world.bots))
        ]
    return out


def train_arena(run: ArenaRun, seed: int, report: Callable[[float], None] | None = None) -> dict:
    """One seed of the arena experiment; returns ``{"rows", "baselines", "summary"}``."""
    from navbot.brain import NavBrain

    ss = np.random.SeedSequence(int(seed)).generate_state(3)
    world_seed, brain_seed, eval_seed = (int(x) for x in ss)
    world = Arena(dict(run.world), seed=world_seed)
    brain = NavBrain(
        world.observation_space,
        world.action_space,
        {"learner": run.learner, "learner_config": dict(run.learner_config)},
        seed=brain_seed % (2**31),
    )
    n = len(world.bots)
    ids = list(range(n))
    steps_per_min = int(round(60.0 / world.control_dt))
    total = int(round(run.minutes * steps_per_min))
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
                run.world, world.layout, epairs, "astar", run.eval_bots, trace=True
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
        "time_ratio": _ratio(final.get("mean_time"), final.get("astar_mean_time")),
        "tuned_time_ratio": _ratio(final.get("mean_time"), final.get("tuned_mean_time")),
    }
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


def _ratio(a, b):
    return None if a is None or not b else a / b


TERRAIN_CHANGES = ("surface", "engine", "current")


def _baselines(run: ArenaRun, layout: dict, pairs: list, seed: int) -> dict:
    """A*+steering with fixed gains (and re-tuned on these pairs), waypoint chasing, random."""
    out = {
        "astar": evaluate(run.world, layout, pairs, "astar", run.eval_bots),
        "straight": evaluate(run.world, layout, pairs, "straight", run.eval_bots),
        "random": evaluate(run.world, layout, pairs, _random_policy(seed), run.eval_bots),
    }
    if run.tuned_baseline:
        from navbot.planning.tuning import grid_for, tune

        def score(gains: dict) -> dict:
            return evaluate(run.world, layout, pairs, "astar", run.eval_bots, steering=gains)

        gains, best, _ = tune(score, grid_for(run.world.get("body", "disc")))
        out["astar_tuned"] = {**best, "gains": gains}
    return out


def _random_policy(seed: int):
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x4A4D]))
    return lambda obs: rng.uniform(-1.0, 1.0, (len(obs), 2))


def _items(stats: dict) -> int:
    return int(stats.get("items", stats.get("cases", 0)) or 0)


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
}


class ArenaKind(RunKind):
    """``kind = "arena"``: arena runs (learners x seeds), metrics over seeds, a plot."""

    metrics = ARENA_METRICS

    def parse(self, raw: dict, ctx) -> tuple[dict, list[str]]:
        from navbot.experiments.scenario import check_config
        from navbot.learners import LEARNERS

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
                _check_change(change)
            except ValueError as exc:
                ctx.fail("change", f"a valid change ({exc})", show_got=False)
        base = {
            "minutes": ctx.number(raw, "minutes", "", lo=1e-6, default=30.0),
            "eval_every": ctx.number(raw, "eval_every", "", lo=1e-6, default=5.0),
            "eval_goals": ctx.int(raw, "eval_goals", "", default=40, maximum=MAX_EVAL_GOALS),
            "eval_bots": ctx.int(raw, "eval_bots", "", default=8, maximum=MAX_EVAL_BOTS),
            "floor_success": ctx.number(raw, "floor_success", "", lo=0, hi=1, default=0.95),
            "floor_efficiency": ctx.number(raw, "floor_efficiency", "", lo=1, default=1.5),
            "baselines": ctx.bool(raw, "baselines", "", True),
            "tuned_baseline": ctx.bool(raw, "tuned_baseline", "", False),
            "traces": ctx.bool(raw, "traces", "", True),
            "after_every": ctx.number(raw, "after_every", "", lo=1e-6, optional=True),
            "change": change,
        }
        _fits(ctx, "", {}, Arena(dict(world), seed=0), change, base["minutes"], base["eval_goals"])
        learners_raw = raw.get("learners")
        if not isinstance(learners_raw, dict) or not learners_raw:
            ctx.fail("learners", "a table of learners, e.g. [learners.case-based]", learners_raw)
        learners = {}
        for label, lt in learners_raw.items():
            w = f"learners.{label}"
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
            own = dict(base)
            own["change"] = lt.get("change", base["change"])
            for key in ("floor_success", "floor_efficiency"):
                own[key] = ctx.number(lt, key, w, lo=0, default=base[key])
            try:
                ArenaRun(**{**own, "world": wcfg, "learner": name, "learner_config": config})
                arena = Arena(dict(wcfg), seed=0)
            except ValueError as exc:
                ctx.fail(f"{w}.world", f"valid arena options ({exc})", show_got=False)
            minutes = ctx.number(lt, "minutes", w, lo=1e-6, default=base["minutes"])
            _fits(ctx, w, lt, arena, own["change"], minutes, base["eval_goals"])
            learners[label] = {
                "learner": name,
                "config": config,
                "world": wcfg,
                "minutes": minutes,
                "change": own["change"],
                "floor_success": own["floor_success"],
                "floor_efficiency": own["floor_efficiency"],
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
                    vals["astar_time_change"].append(_ratio(a1["mean_time"], a0["mean_time"]))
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
            metrics[label] = {k: M.aggregate(v) for k, v in vals.items() if v}
            metrics[label]["per_seed"] = {k: v for k, v in vals.items() if v}
        plots = []
        if make_plots and per:
            from navbot.render.arena_plots import plot_curves, plot_traces

            plots = plot_curves(run_dir, per) + plot_traces(run_dir, per)
        return {"metrics": metrics, "plots": plots}


def _csv(rows: list[dict]) -> bytes:
    import csv
    import io

    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=list(ROW_FIELDS), lineterminator="\n")
    wr.writeheader()
    for r in rows:
        wr.writerow({k: ("" if r.get(k) is None else r[k]) for k in ROW_FIELDS})
    return buf.getvalue().encode()


ARENA = ArenaKind()
