"""Matplotlib figures of arena runs (no pygame): learning curves and side-by-side traces.

``plot_curves``: success, efficiency, collisions per minute and mean time to goal of the
greedy policy over simulated minutes of learning (median over seeds, one line per label),
with the baselines of the final phase as horizontal lines (A*+steering with fixed gains,
re-tuned per surface, waypoint chasing). ``plot_traces``: for each label, the paths of the
learner and of fixed-gain A*+steering from the same starts to the same goals in the final
evaluation of its first seed, on the layout drawn with its terrain.
"""

from __future__ import annotations

import numpy as np

__all__ = ["draw_layout", "plot_curves", "plot_traces"]

KEYS = ("success", "efficiency", "collisions_per_min", "mean_time")
BASE = (
    ("astar", "A*+steering, fixed gains", "--"),
    ("astar_tuned", "A*+steering, re-tuned", ":"),
    ("straight", "waypoint chasing", "-."),
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(run_dir, per: dict[str, list[dict]]) -> list[str]:
    """``arena.png``: the four curves, median over seeds, baselines as horizontal lines."""
    plt = _plt()
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.9))
    for n, (label, recs) in enumerate(per.items()):
        color = f"C{n}"
        xs = [r["minutes"] for r in recs[0]["arena_rows"]]
        for ax, key in zip(axes, KEYS):
            ys = []
            for j in range(len(xs)):
                v = [rc["arena_rows"][j].get(key) for rc in recs if j < len(rc["arena_rows"])]
                v = [x for x in v if x is not None]
                ys.append(float(np.median(v)) if v else np.nan)
            ax.plot(xs, ys, marker="o", ms=3, color=color, label=f"{label} (learner)")
        b = recs[0]["baselines"]
        last = b.get("after", b.get("before", {}))
        for ref, name, ls in BASE:
            if ref not in last:
                continue
            for ax, key in zip(axes, KEYS):
                vals = [
                    rc["baselines"]
                    .get("after", rc["baselines"].get("before", {}))
                    .get(ref, {})
                    .get(key)
                    for rc in recs
                ]
                vals = [v for v in vals if v is not None]
                if vals:
                    ax.axhline(float(np.median(vals)), color=color, ls=ls, lw=1,
                               label=f"{label}: {name}")  # fmt: skip
    for ax, key in zip(axes, KEYS):
        ax.set_xlabel("simulated minutes of learning")
        unit = " (s)" if key == "mean_time" else ""
        ax.set_title(key.replace("_", " ") + unit + " (median over seeds)", fontsize=9)
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(run_dir / "arena.png", dpi=90)
    plt.close(fig)
    return ["arena.png"]


def draw_layout(ax, layout: dict) -> None:
    """Walls, doors, pillars, surfaces (ice blue, mud brown), hills (contours), currents."""
    import matplotlib.patches as mp

    w, h = layout["size"]
    t = layout.get("terrain") or {}
    bg = {"ice": "#dcefff", "mud": "#eadbc8"}
    ax.add_patch(mp.Rectangle((0, 0), w, h, color=bg.get(t.get("surface"), "white"), zorder=0))
    for p in t.get("patches", []):
        x0, y0, x1, y1 = p["rect"]
        ax.add_patch(mp.Rectangle((x0, y0), x1 - x0, y1 - y0, color=bg.get(p["surface"], "white")))
    if t.get("hills"):
        from navbot.worlds.arena.terrain import Terrain, check_terrain

        ter = Terrain(check_terrain(t, (w, h)))
        X, Y = np.meshgrid(np.linspace(0, w, 161), np.linspace(0, h, 121))
        Z = ter.height(np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(X.shape)
        ax.contourf(X, Y, Z, levels=12, cmap="terrain", alpha=0.45, zorder=1)
    for c in t.get("currents", []):
        x0, y0, x1, y1 = c["rect"]
        ax.add_patch(mp.Rectangle((x0, y0), x1 - x0, y1 - y0, color="#e8f5e0", zorder=1))
        vx, vy = c["velocity"]
        for yy in np.linspace(y0 + 1, y1 - 1, 4):
            ax.arrow((x0 + x1) / 2, yy, vx * 0.4, vy * 0.4, width=0.05, color="#6a9955",
                     zorder=2)  # fmt: skip
    for b in layout["boxes"]:
        if not b.get("hidden"):
            x0, y0, x1, y1 = b["rect"]
            ax.add_patch(mp.Rectangle((x0, y0), x1 - x0, y1 - y0, color="#3c3c46", zorder=3))
    for d in layout["doors"]:
        x0, y0, x1, y1 = d["rect"]
        ax.add_patch(mp.Rectangle((x0, y0), x1 - x0, y1 - y0, zorder=3,
                                  color="#3c3c46" if not d["open"] else "#cccccc"))  # fmt: skip
    for c in layout["circles"]:
        if not c.get("hidden"):
            ax.add_patch(mp.Circle(c["center"], c["radius"], color="#3c3c46", zorder=3))
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def plot_traces(run_dir, per: dict[str, list[dict]]) -> list[str]:
    """``traces-<label>.png`` per label: learner and fixed-gain A*+steering, side by side."""
    plt = _plt()
    out = []
    for label, recs in per.items():
        rec = next((r for r in recs if r.get("traces", {}).get("learner")), None)
        if rec is None:
            continue
        tr = rec["traces"]
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
        for ax, key, name in ((axes[0], "learner", "learner"), (axes[1], "astar", "A*+steering")):
            draw_layout(ax, tr["layout"])
            paths = tr.get(key, [])
            for k, p in enumerate(paths):
                xy = np.asarray(p["path"])
                ax.plot(xy[:, 0], xy[:, 1], color=f"C{k % 10}", lw=1.4, zorder=4)
                ax.plot(*p["start"], "o", color=f"C{k % 10}", ms=4, zorder=5)
                ax.plot(*p["goal"], "*" if p["reached"] else "x", color=f"C{k % 10}", ms=9,
                        zorder=5)  # fmt: skip
            reached = sum(p["reached"] for p in paths)
            ax.set_title(f"{label}: {name}, seed {rec['seed']} ({reached}/{len(paths)} reached)",
                         fontsize=9)  # fmt: skip
        fig.tight_layout()
        name = f"traces-{label}.png"
        fig.savefig(run_dir / name, dpi=90)
        plt.close(fig)
        out.append(name)
    return out
