"""Learning-curve plots (matplotlib, Agg backend: never opens a window)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_curves", "plain_ticks"]


def plain_ticks(ax, axis: str = "y") -> None:
    """Plain numbers (50, 100, 200) on a log axis instead of 10^2-style labels."""
    from matplotlib.ticker import FuncFormatter

    def minor(v, _pos) -> str:
        lead = f"{v:.0e}"[0]
        return f"{v:g}" if lead in "235" else ""

    target = ax.yaxis if axis == "y" else ax.xaxis
    target.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    target.set_minor_formatter(FuncFormatter(minor))


def plot_curves(
    path: str | Path,
    curves: dict[str, list[list[dict]]],
    optimum: float | None = None,
    title: str = "",
    x: str = "learning_steps",
    y: str = "mean_steps",
    references: dict[str, float] | None = None,
    logy: bool = False,
) -> Path:
    """Median and min-max spread of ``y`` against ``x`` for each learner's seed curves."""
    from navbot.extras import require

    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for label, runs in curves.items():
        xs = np.array([r[x] for r in runs[0]], dtype=float)
        n = min(len(run) for run in runs)
        ys = np.array([[r[y] for r in run[:n]] for run in runs], dtype=float)
        med = np.median(ys, axis=0)
        # markers at the evaluations: nothing was measured between them
        (line,) = ax.plot(
            xs[:n], med, marker="o", ms=3, lw=1.2, label=f"{label} (median of {len(runs)})"
        )
        if len(runs) > 1:
            ax.fill_between(
                xs[:n], ys.min(axis=0), ys.max(axis=0), alpha=0.2, color=line.get_color()
            )
    if optimum is not None:
        ax.axhline(optimum, color="k", ls="--", lw=1, label=f"optimum {optimum:.1f}")
    for name, value in (references or {}).items():
        ax.axhline(value, color="gray", ls=":", lw=1, label=f"{name} {value:.1f}")
    ax.set_xlabel(x.replace("_", " "))
    ax.set_ylabel(f"greedy {y.replace('_', ' ')}")
    if logy:
        ax.set_yscale("log")
        plain_ticks(ax)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
