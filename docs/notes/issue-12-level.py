"""Issue 12's terrain-change row read from a `navbot run scenarios/arena-terrain-change.toml`
run folder: per label and seed, the level before the change, right after it, the training
goals until back at that level (success within 5 points, efficiency within 10 %), how many
of the evaluations after the change are at it, the lowest success after it, and the
fixed-gain A*+steering baseline's loss on the same pairs.

    python3 docs/notes/issue-12-level.py runs/arena-terrain-change-<time>
"""

import csv
import json
import statistics
import sys
from pathlib import Path


def at_level(row: dict, ref: dict) -> bool:
    return row["success"] >= ref["success"] - 0.05 and row["efficiency"] <= 1.1 * ref["efficiency"]


def main(run_dir: str) -> None:
    run = Path(run_dir)
    summary = json.loads((run / "summary.json").read_text())
    out: dict[str, list] = {}
    for rec in sorted(summary["runs"], key=lambda r: (r["label"], r["seed"])):
        at = rec["task_spec"]["arena"]["change"]["at_minutes"]
        with open(run / rec["csv"]) as fh:
            rows = [{k: float(v) if v else None for k, v in r.items()} for r in csv.DictReader(fh)]
        rows = [r for r in rows if r["success"] is not None and r["efficiency"] is not None]
        ref = [r for r in rows if r["minutes"] <= at][-1]
        after = [r for r in rows if r["minutes"] > at]
        hit = next((r for r in after if at_level(r, ref)), None)
        goals = None if hit is None else int(hit["train_goals"] - ref["train_goals"])
        b = rec["baselines"]
        loss = b["before"]["astar"]["success"] - b["after"]["astar"]["success"]
        tchange = b["after"]["astar"]["mean_time"] / b["before"]["astar"]["mean_time"]
        row = {
            "seed": rec["seed"],
            "before": (ref["success"], round(ref["efficiency"], 3)),
            "right_after": (after[0]["success"], round(after[0]["efficiency"], 3)),
            "goals_to_level": goals,
            "evals_at_level": f"{sum(at_level(r, ref) for r in after)}/{len(after)}",
            "lowest_after": min(r["success"] for r in after),
            "final": (after[-1]["success"], round(after[-1]["efficiency"], 3)),
            "astar_loss": round(loss, 3),
            "astar_time_x": round(tchange, 2),
        }
        out.setdefault(rec["label"], []).append(row)
    for label, rows in out.items():
        print(label)
        for r in rows:
            print("  ", r)
        g = [r["goals_to_level"] for r in rows]
        within = sum(x is not None and x <= 10 for x in g)
        print(
            f"   back within 10 goals: {within}/{len(g)}; median A* loss "
            f"{statistics.median(r['astar_loss'] for r in rows):.3f}, time x"
            f"{statistics.median(r['astar_time_x'] for r in rows):.2f}"
        )


if __name__ == "__main__":
    main(sys.argv[1])
