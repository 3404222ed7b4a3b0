"""Issue 11's Gymnasium row from a `navbot gym` run folder: per seed, the first evaluation
at or above the threshold and whether every later one stays there.

    navbot gym MountainCar-v0 --steps 50000 --seeds 10 --eval-every 2500 \
        --eval-episodes 100 --workers 2 --out runs/gym-mc
    python3 docs/notes/issue-11-gym.py runs/gym-mc [--threshold -110] [--within 10000]
"""

import argparse
import csv
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("--threshold", type=float, default=-110.0)
    ap.add_argument("--within", type=int, default=10000)
    args = ap.parse_args()
    firsts, early, stays, both = [], 0, 0, 0
    seeds = sorted(args.run.glob("seed*/curve.csv"), key=lambda p: int(p.parent.name[4:]))
    for path in seeds:
        with path.open(newline="") as f:
            curve = [(int(r["env_steps"]), float(r["mean_return"])) for r in csv.DictReader(f)]
        first = next((s for s, v in curve if v >= args.threshold), None)
        later = [v for s, v in curve if first is not None and s >= first]
        kept = bool(later) and min(later) >= args.threshold
        firsts.append(first)
        early += first is not None and first <= args.within
        stays += kept
        both += kept and first <= args.within  # issue 17's floor: reached early AND stays
        worst = f"{min(later):.2f}" if later else "-"
        print(f"{path.parent.name}: first >= {args.threshold:g} at {first}, worst later {worst}")
    print(
        f"{len(seeds)} seeds: first within {args.within:,} in {early}; "
        f"every later evaluation >= {args.threshold:g} in {stays}; both in {both}"
    )


if __name__ == "__main__":
    main()
