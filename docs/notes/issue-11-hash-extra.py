"""More bit-identity hashes for pure speed-ups (issue 11, session 7): what issue-11-hash.py
does not reach.

- ``configs``: NavBrain on Mountain-Car (seed 3, 2500 ticks, ``plan(max_updates=200)``
  every 700) for 13 planning configurations (recent replays, no cache, residual / baird /
  nlms-residual, work bounds, alpha_decay, LRU eviction, replay_bonus, max_active, the
  brute index, alpha_start) and the model-free and paper presets, each with Discrete and
  Box actions (Box: FRBA's refinement).
- ``reversal``: 16k ticks, engine reversed every 5000 (seed 0), with memory_age 600 / 4000
  / 600 without remap / none: shifts, remaps, retired entries and their drops.
- ``anneal``: alpha_start, refine_at and q_default -200 (a reward above what Q = q_default
  assumes: the pessimistic epsilon and the young step's gate), 2000 ticks.

Each line is one run's SHA-256 over the actions, the case values and centres and (planning)
the memory's stamps and list positions, with the memory's drop count. Run it before and
after a change: equal lines mean equal runs, bit for bit.

    python3 docs/notes/issue-11-hash-extra.py [configs|reversal|anneal|all]
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

AS = {"alpha_start": 0.3, "alpha_hold": 500, "alpha_ramp": 500}
CONFIGS = [
    {"replay_recent": 5}, {"replay_cache": 0}, {"update": "residual"}, {"update": "baird"},
    {"normalize": "nlms-residual"}, {"replay_work": 400}, {"replay_work": 1500, "replay_recent": 3},
    {"alpha_decay": 2000.0}, {"max_cases": 300}, {"replay_bonus": 0.01}, {"max_active": 12},
    {"index": "brute", "max_cases": 200}, AS, {"preset": "model-free"}, {"preset": "paper"},
]  # fmt: skip
REVERSALS = [{"memory_age": 600}, {"memory_age": 4000}, {"memory_age": 600, "remap": False}, {}]
ANNEAL = [
    AS, {"refine_at": 800, "refine": 0.7}, {**AS, "refine_at": 1500, "refine": 0.7},
    {"q_default": -200.0}, {**AS, "q_default": -200.0},
    {"preset": "model-free", "epsilon": 0.1, "epsilon_when": "pessimistic", "q_default": -200.0},
]  # fmt: skip


def run(extra: dict, box: bool, ticks: int = 2500, flip: int = 0, seed: int = 3) -> str:
    from navbot.brain import NavBrain
    from navbot.worlds import MountainCar

    world = MountainCar()
    cfg = {"learner": "case-based", "learner_config": {"preset": "planning", **extra}}
    act = {"low": [-1.0], "high": [1.0]} if box else {"n": 3}
    brain = NavBrain(MountainCar.observation_space, act, cfg, seed=seed)
    obs = world.reset(seed=seed)[0]
    h = hashlib.sha256()
    for t in range(ticks):
        if flip and t % flip == flip - 1:
            world.amplitude = -world.amplitude
        a = brain.act(obs)
        h.update(np.asarray(a, dtype=np.float64).tobytes())
        push = int(round(float(np.asarray(a).reshape(-1)[0]) + 1)) if box else a
        nxt, r, term, trunc, _ = world.step(push)
        brain.reward(r, terminal=term, truncated=trunc, final_obs=nxt if trunc else None)
        obs = world.reset()[0] if term or trunc else nxt
        if t % 700 == 699:
            brain.plan(max_updates=200)
    L = brain.learner
    cb = L.cases
    h.update(cb.Q[: cb.n].tobytes())
    h.update(cb.Z[: cb.n].tobytes())
    tail = ""
    if L.memory is not None:
        mem = L.memory
        h.update(mem.stamp.tobytes())
        h.update(mem.fpos.tobytes())
        tail = f" dropped={int(mem.meta[0]['dropped'])} nf={int(mem.meta[0]['nf'])}"
    return h.hexdigest()[:16] + tail


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    kinds = ("configs", "reversal", "anneal", "all")
    p.add_argument("which", nargs="?", default="all", choices=kinds)
    args = p.parse_args()
    if args.which in ("configs", "all"):
        for extra in CONFIGS:
            for box in (False, True):
                print(f"{extra!s:60} {'box' if box else 'discrete'} {run(extra, box)}", flush=True)
    if args.which in ("reversal", "all"):
        for extra in REVERSALS:
            h = run(extra, False, ticks=16000, flip=5000, seed=0)
            print(f"reversal {extra!s:51} {h}", flush=True)
    if args.which in ("anneal", "all"):
        for extra in ANNEAL:
            for box in (False, True):
                h = run(extra, box, ticks=2000)
                print(f"{extra!s:60} {'box' if box else 'discrete'} {h}", flush=True)


if __name__ == "__main__":
    main()
