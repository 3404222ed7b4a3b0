"""A side-by-side table of a curve run: greedy mean steps at given budgets, steps to levels.

For each learner label of a run folder (``curves/<label>-seed<k>.csv``, as ``navbot run``
writes them): the median over seeds of the greedy mean steps at each ``--at`` budget (the
evaluation at that learning step; a seed without one there is left out) and the median
number of learning steps until the first evaluation at or below each ``--levels`` value
("never" counts as later than any budget)::

    python -m navbot.experiments.curve_table runs/tiles-... --at 5000,10000,20000 --levels 60,55
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np

from navbot.experiments.runner import read_curve_csv

__all__ = ["curve_table", "main"]

_CSV = re.compile(r"^(?P<label>.+)-seed(?P<seed>\d+)\.csv$")


def _runs(run_dir: Path) -> dict[str, dict[int, list[dict]]]:
    folder = run_dir / "curves"
    if not folder.is_dir():
        raise ValueError(f"{run_dir}: no curves/ folder (not a navbot curve run)")
    out: dict[str, dict[int, list[dict]]] = {}
    for path in sorted(folder.glob("*.csv")):
        m = _CSV.match(path.name)
        if m:
            out.setdefault(m["label"], {})[int(m["seed"])] = read_curve_csv(path)
    if not out:
        raise ValueError(f"{folder}: no <label>-seed<k>.csv curves")
    return out


def _fmt(v: float) -> str:
    return "never" if math.isinf(v) else f"{v:.1f}" if v < 1000 else f"{v / 1000:g}k"


def curve_table(
    run_dir: str | Path, at: list[int], levels: list[float], seeds: int | None = None
) -> str:
    """The Markdown table (see the module docstring); ``seeds``: only seeds 0..seeds-1."""
    runs = _runs(Path(run_dir))
    if seeds is not None:
        runs = {k: {s: v for s, v in r.items() if s < seeds} for k, r in runs.items()}
        runs = {k: r for k, r in runs.items() if r}
    head = ["learner", "seeds", *(f"{_fmt(a)}" for a in at)]
    head += [f"steps to first <= {lv:g}" for lv in levels]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, seeds in runs.items():
        row = [label, str(len(seeds))]
        for a in at:
            vals = [
                float(r["mean_steps"])
                for rows in seeds.values()
                for r in rows
                if int(r["learning_steps"]) == a
            ]
            row.append(_fmt(float(np.median(vals))) if vals else "-")
        for lv in levels:
            firsts = []
            for rows in seeds.values():
                hit = [int(r["learning_steps"]) for r in rows if float(r["mean_steps"]) <= lv]
                firsts.append(float(hit[0]) if hit else math.inf)
            row.append(_fmt(float(np.median(firsts))))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _ints(text: str) -> list[int]:
    try:
        vals = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected integers like 5000,10000, got {text!r}"
        ) from None
    if any(v < 0 for v in vals):
        raise argparse.ArgumentTypeError(f"budgets must be >= 0, got {text!r}")
    return vals


def _floats(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers like 60,55, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"levels must be finite, got {text!r}")
    return vals


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m navbot.experiments.curve_table")
    p.add_argument("run_dir", nargs="+", help="run folders written by navbot run")
    p.add_argument("--at", type=_ints, default=[5000, 10000, 20000, 50000, 200000])
    p.add_argument("--levels", type=_floats, default=[60.0, 55.0, 52.0])
    p.add_argument("--seeds", type=int, default=None, help="only seeds 0..N-1")
    args = p.parse_args(argv)
    try:
        for d in args.run_dir:
            print(f"{d}:")
            print(curve_table(d, args.at, args.levels, args.seeds))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
