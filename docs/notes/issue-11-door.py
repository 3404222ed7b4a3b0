"""Issue 11's door row, diagnosed: which evaluation pairs lost their route when the door
closed, how a learner does on them and on the others, and how ambiguous the learner's
inputs become (docs/notes/issue-11.md, session 4).

    python3 docs/notes/issue-11-door.py groups [LABEL] [SEED]   # trains one seed (~60 s CPU)
    python3 docs/notes/issue-11-door.py alias [KINDS]           # no training (~20 s CPU)

``groups`` runs one seed of ``scenarios/arena-change-planning.toml`` (learner LABEL,
default "planning"; no baselines or traces) and, at every evaluation after the change,
also evaluates the pairs whose route changed (the closed-door geodesic is more than 5 %
longer than with every door open) and the others, separately.

``alias`` draws 3000 random (bot at rest, goal) states in the rooms layout, door open and
door closed, and for each state the heading (in the goal-aligned frame the learner sees)
that descends the geodesic fastest. It prints the mean share of each state's input-space
neighbours (normalized inputs within r) whose best heading is more than 90 degrees off.
KINDS (comma-separated arena ``extra_obs`` kinds, e.g. ``position,goal``) adds those inputs.
"""

from __future__ import annotations

import copy
import sys

import numpy as np

import navbot.experiments.arena_train as arena_train
from navbot.experiments.arena import ARENA
from navbot.experiments.scenario import load_scenario
from navbot.worlds.arena import Arena
from navbot.worlds.arena_layouts import clearance, get_layout

SCENARIO = "scenarios/arena-change-planning.toml"


def _changed(world_cfg: dict, layout: dict, pairs: list) -> list[bool]:
    opened = copy.deepcopy(layout)
    for d in opened["doors"]:
        d["open"] = True
    one = {**world_cfg, "n_bots": 1, "player": False}
    wo = Arena({**one, "layout": opened}, seed=0)
    wc = Arena({**one, "layout": copy.deepcopy(layout)}, seed=0)
    return [wc.lower_bound(s, g) > wo.lower_bound(s, g) * 1.05 + 0.1 for s, g in pairs]


def groups(label: str, seed: int) -> None:
    sc = load_scenario(SCENARIO)
    task = next(t for _, t in ARENA.tasks(sc) if t["label"] == label and t["seed"] == 0)
    run = arena_train.ArenaRun(**{**task["arena"], "baselines": False, "traces": False})
    real = arena_train.evaluate

    def evaluate(world_cfg, layout, pairs, policy, n_bots=8, seed=0, steering=None, trace=False):
        res = real(world_cfg, layout, pairs, policy, n_bots, seed, steering, trace)
        if all(d["open"] for d in layout["doors"]):
            return res
        flags = _changed(world_cfg, layout, pairs)
        parts = []
        for name, want in (("route changed", True), ("unchanged", False)):
            ps = [p for p, c in zip(pairs, flags, strict=True) if c == want]
            r = real(world_cfg, layout, ps, policy, min(n_bots, len(ps)), seed) if ps else {}
            parts.append(f"{name} {len(ps)}: {r.get('success', float('nan')):.3f}")
        print(f"  success {res['success']:.3f} ({', '.join(parts)})", flush=True)
        return res

    arena_train.evaluate = evaluate  # the scenario's own evaluation, plus the two groups
    out = arena_train.train_arena(run, seed)
    for r in out["rows"]:
        print(r["minutes"], "train goals", r["train_goals"], "success", r["success"])


def _states(closed: bool, rng, n: int = 3000, extra=()):
    cfg = {"layout": copy.deepcopy(get_layout("rooms")), "route_hint": False, "n_bots": 1}
    cfg["extra_obs"] = list(extra)
    w = Arena({**cfg, "player": False}, seed=0)
    wo = Arena({**cfg, "layout": copy.deepcopy(get_layout("rooms")), "player": False}, seed=0)
    if closed:
        w.set_door("door_south", False)
    lo, hi = w.observation_space.low, w.observation_space.high
    ang = np.linspace(-np.pi, np.pi, 32, endpoint=False)
    xs, heads, changed = [], [], []
    while len(xs) < n:
        s, g = rng.uniform([0, 0], [16, 12]), rng.uniform([0, 0], [16, 12])
        cl = clearance(w.layout, np.stack([s, g]))
        if cl.min() < 0.6 or np.hypot(*(g - s)) < 3:
            continue
        w.place(0, s, g)
        ex, ey = w.frame_basis(0)
        steps = [s + 0.4 * (np.cos(a) * ex + np.sin(a) * ey) for a in ang]
        heads.append(ang[int(np.argmin([w.geodesic(g, p) for p in steps]))])
        xs.append((w.observe()[0] - lo) / (hi - lo))
        changed.append(w.lower_bound(s, g) > wo.lower_bound(s, g) * 1.05 + 0.1)
    return np.array(xs), np.array(heads), np.array(changed)


def alias(extra=()) -> None:
    rng = np.random.default_rng(0)
    for closed in (False, True):
        x, th, ch = _states(closed, rng, extra=extra)
        d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
        np.fill_diagonal(d, np.inf)
        off = np.abs((th[:, None] - th[None, :] + np.pi) % (2 * np.pi) - np.pi) > np.pi / 2
        for r in (0.1, 0.2, 0.3):
            near = d < r
            has = near.any(1)
            share = (near & off).sum(1) / np.maximum(near.sum(1), 1)
            line = f"door {'closed' if closed else 'open'}, r = {r}: {share[has].mean():.3f}"
            if closed:
                line += (
                    f" (route changed: {share[has & ch].mean():.3f}, {int((has & ch).sum())} "
                    f"states; unchanged: {share[has & ~ch].mean():.3f})"
                )
            print(line, flush=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["alias"]:
        alias(sys.argv[2].split(",") if len(sys.argv) > 2 else ())
    else:
        groups(
            sys.argv[2] if len(sys.argv) > 2 else "planning",
            int(sys.argv[3]) if len(sys.argv) > 3 else 0,
        )
