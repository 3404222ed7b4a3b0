"""Issue 12, session 7: how far under a scenario's fixed A* time the lower bound lets anyone go.

    python3 docs/notes/issue-12-bound.py scenarios/arena-slopes.toml \
        docs/img/arena-slopes-curves.csv

Per seed, on the scenario's evaluation pairs (``train_arena``'s world and evaluation seeds):
the mean of the pairs' lower bounds (the route at top speed, the time-to-goal floor of a bot
that keeps to the route's ground and its top speed) and of the geometric bound (the same
world with ``steep_cost = 0``), against 0.8x the fixed A*'s mean time in the curves CSV's
final row. Where 0.8x A* is under the mean bound, no such policy reaching every goal meets
the 0.8x row on that seed. Cheap: no driving, only the pairs and the distance fields.
"""

import csv
import sys

import numpy as np

from navbot.experiments.arena_eval import eval_pairs
from navbot.experiments.arena_train import run_seeds
from navbot.experiments.scenario import load_scenario
from navbot.worlds.arena import Arena

scen = load_scenario(sys.argv[1])
label = scen.labels[0]
world_cfg = scen.spec["learners"][label]["world"]
rows = [r for r in csv.DictReader(open(sys.argv[2])) if r["label"] == label]
last = max(float(r["minutes"]) for r in rows)
astar = {int(r["seed"]): float(r["astar_mean_time"]) for r in rows if float(r["minutes"]) == last}
learner = {int(r["seed"]): float(r["mean_time"]) for r in rows if float(r["minutes"]) == last}
print("seed | mean bound (s) | geometric | fixed A* mean | 0.8x A* | learner | 0.8x A* / bound"
      " | / geometric")  # fmt: skip
ratios, geos = [], []
for seed in sorted(astar):
    ws, _, es = run_seeds(seed)
    world = Arena(dict(world_cfg), seed=ws)
    geo = Arena({**world_cfg, "steep_cost": 0.0}, seed=ws)
    pairs = eval_pairs(world, scen.spec["eval_goals"], es)
    lb = np.mean([world.lower_bound(s, g) for s, g in pairs])
    lg = np.mean([geo.lower_bound(s, g) for s, g in pairs])
    r = 0.8 * astar[seed] / lb
    ratios.append(r)
    geos.append(0.8 * astar[seed] / lg)
    print(f"{seed} | {lb:.3f} | {lg:.3f} | {astar[seed]:.3f} | {0.8 * astar[seed]:.3f} | "
          f"{learner[seed]:.3f} | {r:.3f} | {geos[-1]:.3f}")  # fmt: skip
for name, v in (("bound", ratios), ("geometric bound", geos)):
    under = sum(x < 1 for x in v)
    print(f"median 0.8x A* / mean {name}: {np.median(v):.3f} (under 1 in {under} of {len(v)})")
