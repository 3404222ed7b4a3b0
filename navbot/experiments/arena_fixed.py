"""Fixed policies on an arena scenario's evaluation pairs: no learning, the same pairs.

Each option alone (with and without the shield) and the A*+steering baseline, on the
``eval_goals`` pairs of each seed that ``train_arena`` draws for that seed (the same world
seed and evaluation seed), so their figures sit beside the learner's::

    python3 -m navbot.experiments.arena_fixed scenarios/arena-ice.toml --seeds 10 \\
        --policies arrive,arrive+shield,chase,chase+shield,astar --out runs/ice-fixed.json

The scenario is read by the harness's loader (``load_scenario``: unknown keys and bad
``[world]`` fields are named as ``navbot run`` names them); the world is the one
``train_arena`` runs for the learner label ``--label`` (default: the first), with that
label's own ``world`` overrides. A policy is an option name of that world (``+shield``: with
the shield on), or ``astar`` (fixed gains) or ``straight`` (waypoint chasing). Prints the
medians over seeds (min-max) of success, mean time (s), collisions per minute, efficiency
and, with the shield, the share of decisions it overrode; ``--out`` writes every seed's
figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from navbot.experiments.arena_eval import eval_pairs, evaluate
from navbot.experiments.arena_train import run_seeds
from navbot.worlds.arena import Arena
from navbot.worlds.arena.options import DEFAULT_OPTIONS

__all__ = ["fixed_policies", "main"]

FIELDS = ("success", "mean_time", "collisions_per_min", "efficiency", "shielded")


def _policy(world_cfg: dict, name: str):
    """(the world config, the evaluate policy) of one policy name."""
    if name in ("astar", "straight"):
        return world_cfg, name
    option, _, extra = name.partition("+")
    if extra not in ("", "shield"):
        raise ValueError(f"policy {name!r}: expected an option name, optionally +shield")
    cfg = {**world_cfg, "shield": extra == "shield"}
    names = list(world_cfg.get("options", DEFAULT_OPTIONS))
    if option not in names:
        raise ValueError(f"policy {name!r}: {option!r} is not one of the world's options {names}")
    k = list(names).index(option)
    return cfg, lambda obs: np.full(len(obs), k)


def fixed_policies(world_cfg: dict, policies: list[str], seeds: list[int], eval_goals: int,
                   eval_bots: int) -> dict[str, list[dict]]:  # fmt: skip
    """Per policy, one ``evaluate`` result per seed on that seed's evaluation pairs."""
    out: dict[str, list[dict]] = {p: [] for p in policies}
    built = {p: _policy(world_cfg, p) for p in policies}
    for seed in seeds:
        world_seed, _, eval_seed = run_seeds(seed)
        world = Arena(dict(world_cfg), seed=world_seed)
        pairs = eval_pairs(world, eval_goals, eval_seed)
        for p, (cfg, pol) in built.items():
            res = evaluate(cfg, world.layout, pairs, pol, eval_bots, eval_seed)
            out[p].append({"seed": seed, **{k: res.get(k) for k in FIELDS}})
    return out


def _fmt(vals: list) -> str:
    v = [x for x in vals if x is not None]
    if not v:
        return "-"
    return f"{np.median(v):.3g} ({min(v):.3g}-{max(v):.3g})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m navbot.experiments.arena_fixed",
                                 description=__doc__.split("\n")[0])  # fmt: skip
    ap.add_argument("scenario", help="an arena scenario file (its [world], eval_goals, eval_bots)")
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    ap.add_argument("--policies", default="chase,chase+shield,astar",
                    help="comma-separated policy names (see the module notes)")  # fmt: skip
    ap.add_argument("--label", help="the learner label whose world is driven (default: the first)")
    ap.add_argument("--out", help="write every seed's figures to this JSON file")
    args = ap.parse_args(argv)
    from navbot.experiments.scenario import ScenarioError, load_scenario

    path = Path(args.scenario)
    if args.seeds < 1:
        raise SystemExit(f"--seeds must be >= 1, got {args.seeds}")
    try:
        scen = load_scenario(path)
    except ScenarioError as exc:
        raise SystemExit(str(exc)) from exc
    if scen.kind != "arena":
        raise SystemExit(f"{path}: kind = 'arena' expected, got {scen.kind!r}")
    label = args.label or scen.labels[0]
    if label not in scen.labels:
        raise SystemExit(f"--label {label!r}: not a learner label of {path} ({scen.labels})")
    world = scen.spec["learners"][label]["world"]
    policies = [p for p in args.policies.split(",") if p]
    goals, bots = scen.spec["eval_goals"], scen.spec["eval_bots"]
    try:
        res = fixed_policies(world, policies, list(range(args.seeds)), goals, bots)
    except ValueError as exc:
        raise SystemExit(f"{path}: {exc}") from exc
    print(f"{path.name} ({label}), {args.seeds} seeds, medians (min-max)")
    print("policy | " + " | ".join(FIELDS))
    for p, rows in res.items():
        print(f"{p} | " + " | ".join(_fmt([r[k] for r in rows]) for k in FIELDS))
    if args.out:
        from navbot.io import atomic_write_bytes

        doc = {"scenario": str(path), "label": label, "seeds": args.seeds, "policies": res}
        atomic_write_bytes(Path(args.out), json.dumps(doc, indent=1).encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
