"""Plots of the "curve" kind: curves.png (median, min-max over seeds) and recovery.png."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from navbot.experiments.curve_metrics import _change_points
from navbot.extras import require
from navbot.plots import plain_ticks

__all__ = ["plot_run"]


def _on_grid(runs: list[list[dict]], xs: np.ndarray, y: str = "mean_steps") -> np.ndarray:
    return np.array(
        [np.interp(xs, [r["learning_steps"] for r in rows], [r[y] for r in rows]) for rows in runs]
    )


def _mark_evaluations(ax, runs: list[list[dict]], color) -> None:
    """Markers at the evaluation points (the lines between them are interpolation)."""
    ex = np.array([r["learning_steps"] for r in runs[0]], dtype=float)
    ex = ex[ex <= min(r[-1]["learning_steps"] for r in runs)]
    ax.plot(ex, np.median(_on_grid(runs, ex), axis=0), "o", ms=2.5, color=color)


def plot_run(scenario, run_dir: Path, curves: dict, refs: dict) -> list[str]:
    """``curves.png`` (median and min-max over seeds vs learning steps, optimum, heuristic);
    ``recovery.png`` for reversals (greedy steps vs episodes after each reversal)."""
    matplotlib = require("matplotlib", "plots")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = scenario.spec
    drift = spec["schedule"]["kind"] == "drift"
    made = []
    if not curves:
        return made
    fig, axes = plt.subplots(
        1,
        2 if drift else 1,
        figsize=(13 if drift else 9, 5.5),
        squeeze=False,
        gridspec_kw={"width_ratios": [3, 1]} if drift else None,
    )
    ax = axes[0][0]
    end = 0
    first_runs = None
    for run, by_seed in curves.items():
        runs = [by_seed[s] for s in sorted(by_seed)]
        first_runs = first_runs or runs
        end = max(end, min(r[-1]["learning_steps"] for r in runs))
        xs = np.linspace(0, min(r[-1]["learning_steps"] for r in runs), 1500)
        ys = _on_grid(runs, xs)
        ls = "--" if "@" in run else "-"
        (line,) = ax.plot(
            xs, np.median(ys, axis=0), ls=ls, lw=1.3, label=f"{run} (median of {len(runs)})"
        )
        if len(runs) > 1:
            ax.fill_between(xs, ys.min(axis=0), ys.max(axis=0), alpha=0.15, color=line.get_color())
        _mark_evaluations(ax, runs, line.get_color())
    amps = refs.get("amplitudes")
    if drift and amps and first_runs:
        xs = np.linspace(0, end, 1500)
        from navbot.schedules import schedule_from_dict

        sched = schedule_from_dict(spec["schedule"])
        ep_t = _on_grid(first_runs[:1], xs, y="episodes")[0]
        a_t = np.abs([sched.amplitude(int(e)) for e in ep_t])
        if "optimum" in refs:
            ax.plot(
                xs,
                np.interp(a_t, amps, refs["optimum"]["mean"]),
                "k-",
                lw=0.8,
                label="optimum at A_t (seed 0's schedule)",
            )
        ax.plot(
            xs,
            np.interp(a_t, amps, refs["heuristic"]["mean"]),
            color="gray",
            ls=":",
            lw=0.8,
            label="velocity heuristic at A_t",
        )
        side = axes[0][1]
        if "optimum" in refs:
            side.plot(
                amps,
                refs["optimum"]["mean"],
                "ko-",
                label=f"optimum ({refs['optimum']['grid']}² grid)",
            )
        side.plot(amps, refs["heuristic"]["mean"], "s:", color="gray", label="velocity heuristic")
        side.set_xlabel("engine amplitude A")
        side.set_ylabel("greedy mean steps")
        side.set_title("how the limit moves with A")
        side.grid(alpha=0.3)
        side.legend(fontsize=8)
    elif amps:
        if "optimum" in refs:
            ax.axhline(
                refs["optimum"]["mean_at_a0"],
                color="k",
                ls="--",
                lw=1,
                label=f"optimum {refs['optimum']['mean_at_a0']:.1f} "
                f"(value iteration, {refs['optimum'].get('grid', '?')}² grid)",
            )
        ax.axhline(
            refs["heuristic"]["mean_at_a0"],
            color="gray",
            ls=":",
            lw=1,
            label=f"velocity heuristic {refs['heuristic']['mean_at_a0']:.1f}",
        )
    if spec["schedule"]["kind"] == "reversal" and first_runs:
        rows0 = first_runs[0]
        for k, cp in enumerate(_change_points(spec, rows0[-1]["episodes"])):
            x = np.interp(cp, [r["episodes"] for r in rows0], [r["learning_steps"] for r in rows0])
            ax.axvline(x, color="r", lw=0.6, alpha=0.5, label="engine reversed" if k == 0 else None)
    ax.set_xlabel("learning steps")
    ax.set_ylabel(f"greedy mean steps ({spec['eval_grid']}² starts, cap {spec['eval_cap']})")
    ax.set_yscale("log")
    plain_ticks(ax)
    ax.set_title(
        f"{scenario.name}" + (" (quick)" if scenario.quick else "") + ": median, min-max over seeds"
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(run_dir / "curves.png", dpi=110)
    plt.close(fig)
    made.append("curves.png")
    if spec["schedule"]["kind"] == "reversal" and spec["dense_eval"]:
        every = spec["schedule"]["every"]
        after = spec["dense_eval"]["after"]
        fig, ax = plt.subplots(figsize=(9, 5))
        for run, by_seed in curves.items():
            for k, cp in enumerate(
                _change_points(spec, min(r[-1]["episodes"] for r in by_seed.values()))[:4]
            ):  # the first four reversals: enough to read, cheap to draw
                xs = np.arange(-2 * spec["dense_eval"]["every"], after + 1)
                ys = []
                for rows in by_seed.values():
                    sel = [r for r in rows if cp - every // 2 < r["episodes"] <= cp + after]
                    ys.append(
                        np.interp(
                            xs + cp, [r["episodes"] for r in sel], [r["mean_steps"] for r in sel]
                        )
                    )
                ax.plot(xs, np.median(ys, axis=0), label=f"{run}, reversal {k + 1} (episode {cp})")
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel("learning episodes after the reversal")
        ax.set_ylabel("greedy mean steps (median over seeds)")
        ax.set_yscale("log")
        plain_ticks(ax)
        ax.set_title(
            f"{scenario.name}: recovery after each reversal "
            f"(eval every {spec['dense_eval']['every']} episodes)"
        )
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(run_dir / "recovery.png", dpi=110)
        plt.close(fig)
        made.append("recovery.png")
    return made
