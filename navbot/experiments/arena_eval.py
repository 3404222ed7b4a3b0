"""Arena evaluation: fixed (start, goal) pairs driven by a policy in a fresh arena, the
per-goal metrics, and the mid-run changes (checked and applied).

A policy is "astar" (A*+steering with given gains), "straight" (waypoint chasing with the
route hint) or a batch function ``obs -> actions``. Each start is a teleport; a goal not
reached within ``timeout_factor`` x its lower bound is given up and counts at that time.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np

from navbot.worlds.arena import Arena
from navbot.worlds.arena_layouts import clearance

__all__ = [
    "TERRAIN_CHANGES",
    "apply_change",
    "check_change",
    "eval_pairs",
    "evaluate",
    "goal_metrics",
    "random_policy",
    "shielded_share",
]

#: changes of the ground or the engine: evaluated on the same pairs before and after
TERRAIN_CHANGES = ("surface", "engine", "current")


def check_change(ch: dict) -> None:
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
        / world.decision_dt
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
    out["shielded"] = shielded_share(world.shield_stats)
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


def shielded_share(stats) -> float | None:
    """The share of decisions the shield overrode, from ``Arena.shield_stats`` (overridden,
    decisions); None when there were no shield decisions."""
    over, decisions = (int(x) for x in stats)
    return over / decisions if decisions else None


def random_policy(seed: int):
    """Uniform random actions in [-1, 1]^2, from a stream of its own."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x4A4D]))
    return lambda obs: rng.uniform(-1.0, 1.0, (len(obs), 2))
