"""Issue 11's Mountain-Car floors from a `navbot run scenarios/planning.toml` run folder.

    python3 docs/notes/issue-11-floors.py runs/planning

Per learner label, medians over seeds: the greedy mean at 1k..50k, the learning steps to
the first evaluation <= 60 / <= 55 / <= 52, and stability (the worst evaluation after the
first <= 52; the floor is "no later evaluation above 53").
"""

import csv
import sys
from pathlib import Path

import numpy as np

run = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/planning")
labels = sorted({p.name.rsplit("-seed", 1)[0] for p in (run / "curves").glob("*-seed*.csv")})
for label in labels:
    curves = []
    for p in sorted((run / "curves").glob(f"{label}-seed*.csv")):
        if "@" in p.name:
            continue
        rows = list(csv.DictReader(p.open()))
        curves.append({int(r["learning_steps"]): float(r["mean_steps"]) for r in rows})
    if not curves:
        continue
    steps = sorted(set.intersection(*(set(c) for c in curves)))
    at = [s for s in (1000, 2000, 3000, 5000, 10000, 15000, 20000, 30000, 50000) if s in steps]
    med = " ".join(f"{s // 1000}k {np.median([c[s] for c in curves]):.1f}" for s in at)
    print(f"{label} ({len(curves)} seeds): {med}")

    def first(c, level):
        return next((s for s in sorted(c) if c[s] <= level), None)

    for level in (60, 55, 52):
        f = [first(c, level) for c in curves]
        m = np.median([np.inf if x is None else x for x in f])  # never counts as infinite
        print(f"  first <= {level}: median {'never' if np.isinf(m) else int(m)}, per seed {f}")
    worst = []
    for c in curves:
        f = first(c, 52)
        later = [v for s, v in c.items() if f is not None and s > f]
        worst.append(max(later) if later else None)
    ok = sum(1 for w in worst if w is not None and w <= 53)
    print(f"  worst evaluation after the first <= 52, per seed: {worst}")
    print(f"  {ok} of {len(worst)} seeds stay <= 53 after their first <= 52")
