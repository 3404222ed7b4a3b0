"""Learning-curve plots (matplotlib, Agg backend: never opens a window)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_curves"]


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
        (line,) = ax.plot(xs[:n], med, label=f"{label} (median of {len(runs)})")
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
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
