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

from navbot.experiments.harness import RunKind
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
    """a mid-run change: {at_minutes, kind = door|move, name, open | center}"""
    floor_success: float = 0.95
    """the success floor"""
    floor_efficiency: float = 1.5
    """the efficiency floor"""
    baselines: bool = True
    """also evaluate A*+steering and the straight-line reference on the same pairs"""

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
    allowed = {"at_minutes", "kind", "name", "open", "center"}
    unknown = sorted(set(ch) - allowed)
    if unknown:
        raise ValueError(f"arena change: unknown key(s) {unknown}; expected {sorted(allowed)}")
    at = ch.get("at_minutes")
    if isinstance(at, bool) or not isinstance(at, int | float) or not at > 0:
        raise ValueError(f"arena change at_minutes must be a number > 0, got {at!r}")
    if ch.get("kind") not in ("door", "move"):
        raise ValueError(f"arena change kind must be 'door' or 'move', got {ch.get('kind')!r}")
    if not isinstance(ch.get("name"), str):
        raise ValueError(f"arena change name must be a string, got {ch.get('name')!r}")
    if ch["kind"] == "move" and "center" not in ch:
        raise ValueError("arena change kind 'move' needs center = [x, y]")


def apply_change(world: Arena, ch: dict) -> None:
    if ch["kind"] == "door":
        world.set_door(ch["name"], bool(ch.get("open", False)))
    else:
        world.move_obstacle(ch["name"], ch["center"])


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
    """success, efficiency (median over reached) and collisions per bot-minute of records."""
    if not records:
        return {"success": None, "efficiency": None, "collisions_per_min": None, "goals": 0}
    ok = [
        r for r in records if r["reached"] and r["time"] <= timeout_factor * r["lower_bound"] + 1e-9
    ]
    minutes = sum(r["time"] for r in records) / 60.0
    eff = [r["time"] / r["lower_bound"] for r in ok if r["lower_bound"] > 0]
    return {
        "success": len(ok) / len(records),
        "efficiency": float(np.median(eff)) if eff else None,
        "collisions_per_min": sum(r["collisions"] for r in records) / max(minutes, 1e-9),
        "goals": len(records),
    }


def evaluate(
    world_cfg: dict,
    layout: dict,
    pairs: list,
    policy: str | Callable,
    n_bots: int = 8,
    seed: int = 0,
) -> dict:
    """Drive ``pairs`` in a fresh arena with ``policy``: "astar", "straight", or a batch
    function ``obs -> actions``; returns ``goal_metrics`` of the pairs."""
    from navbot.planning.steering import AStarSteering, straight_line_actions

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
    ctl = AStarSteering(world) if policy == "astar" else None
    obs = world.observe()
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
        obs, *_ = world.step(acts)
    return goal_metrics(world.records, world.config.timeout_factor)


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
        for j in range(1, 11):
            s = change_step + int(round(j * run.eval_every * steps_per_min / 5))
            if s < total:
                eval_steps.add(s)
    pairs = eval_pairs(world, run.eval_goals, eval_seed)
    baselines: dict[str, dict] = {}
    rows: list[dict] = []

    def greedy(obs):
        return brain.act_batch(obs, explore=False)

    def do_eval(step: int) -> None:
        phase = "after" if change_step is not None and step > change_step else "before"
        if phase == "after" and change_step is not None:
            epairs = eval_pairs(world, run.eval_goals, eval_seed + 1)
        else:
            epairs = pairs
        res = evaluate(run.world, world.layout, epairs, greedy, run.eval_bots, eval_seed)
        if run.baselines and phase not in baselines:
            baselines[phase] = {
                "astar": evaluate(run.world, world.layout, epairs, "astar", run.eval_bots),
                "straight": evaluate(run.world, world.layout, epairs, "straight", run.eval_bots),
                "random": evaluate(
                    run.world, world.layout, epairs, _random_policy(eval_seed), run.eval_bots
                ),
            }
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
    return {"rows": rows, "baselines": baselines, "summary": summary}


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
}


class ArenaKind(RunKind):
    """``kind = "arena"``: arena runs (learners x seeds), metrics over seeds, a plot."""

    metrics = ARENA_METRICS

    def parse(self, raw: dict, ctx) -> tuple[dict, list[str]]:
        from navbot.experiments.scenario import check_config
        from navbot.learners import LEARNERS

        ctx.only(raw, "", ARENA_KEYS)
        seeds_raw = raw.get("seeds", 1)
        if isinstance(seeds_raw, list):
            if not seeds_raw or not all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds_raw
            ):
                ctx.fail("seeds", "an integer count >= 1 or an array of integers >= 0", seeds_raw)
            seeds = list(seeds_raw)
        else:
            seeds = list(range(ctx.int(raw, "seeds", "", default=1)))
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
            "eval_goals": ctx.int(raw, "eval_goals", "", default=40),
            "eval_bots": ctx.int(raw, "eval_bots", "", default=8),
            "floor_success": ctx.number(raw, "floor_success", "", lo=0, hi=1, default=0.95),
            "floor_efficiency": ctx.number(raw, "floor_efficiency", "", lo=1, default=1.5),
            "baselines": ctx.bool(raw, "baselines", "", True),
            "change": change,
        }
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
                Arena(dict(wcfg), seed=0)
            except ValueError as exc:
                ctx.fail(f"{w}.world", f"valid arena options ({exc})", show_got=False)
            learners[label] = {
                "learner": name,
                "config": config,
                "world": wcfg,
                "minutes": ctx.number(lt, "minutes", w, lo=1e-6, default=base["minutes"]),
                "change": own["change"],
                "floor_success": own["floor_success"],
                "floor_efficiency": own["floor_efficiency"],
            }
        return {**base, "seeds": seeds, "learners": learners}, list(learners)

    def tasks(self, scenario) -> list[tuple[str, dict]]:
        spec = scenario.spec
        out = []
        for label, lt in spec["learners"].items():
            run = {k: spec[k] for k in ("eval_every", "eval_goals", "eval_bots", "baselines")}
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
            "wall_seconds": time.perf_counter() - t0,
        }

    def write_result(self, run_dir, task_id: str, task: dict, value: dict) -> dict:
        from navbot.io import atomic_write_bytes

        csv = f"curves/{task_id}.csv"  # the record keeps the rows: the baselines are not in it
        atomic_write_bytes(run_dir / csv, _csv(value["arena_rows"]))
        return {"csv": csv, **value}

    def report(self, scenario, run_dir, records: list[dict], make_plots: bool = True) -> dict:
        from navbot.experiments import metrics as M

        per: dict[str, list[dict]] = {}
        for rec in records:
            if not rec.get("ok") or "arena_rows" not in rec:
                continue
            per.setdefault(rec["label"], []).append(rec)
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
                for k in ("recovery_goals", "recovery_minutes", "success_after_change"):
                    if k in s:
                        vals[k].append(s[k])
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
        plots = _plot(scenario, run_dir, per) if make_plots else []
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


def _plot(scenario, run_dir, per: dict[str, list[dict]]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not per:
        return []
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for label, recs in per.items():
        xs = [r["minutes"] for r in recs[0]["arena_rows"]]
        for ax, key in zip(axes, ("success", "efficiency", "collisions_per_min")):
            ys = []
            for j in range(len(xs)):
                v = [rc["arena_rows"][j][key] for rc in recs if j < len(rc["arena_rows"])]
                v = [x for x in v if x is not None]
                ys.append(float(np.median(v)) if v else np.nan)
            ax.plot(xs, ys, marker="o", ms=3, label=label)
    first = next(iter(per.values()))
    b = first[0]["baselines"].get("before", {})
    for ax, key in zip(axes, ("success", "efficiency", "collisions_per_min")):
        if "astar" in b and b["astar"].get(key) is not None:
            ax.axhline(b["astar"][key], color="k", ls="--", lw=1, label="A*+steering")
        ax.set_xlabel("simulated minutes of learning")
        ax.set_title(key.replace("_", " ") + " (median over seeds)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(run_dir / "arena.png", dpi=90)
    plt.close(fig)
    return ["arena.png"]


ARENA = ArenaKind()
