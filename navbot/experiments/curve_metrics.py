"""Metrics and references of the "curve" kind: levels, recovery, drift, optimum, heuristic."""

from __future__ import annotations

import numpy as np

from navbot.experiments import metrics as M

__all__ = ["CURVE_METRICS", "curve_metrics", "reference_amplitudes", "references"]

CURVE_METRICS = {
    "final_mean_steps",
    "level_at_steps",
    "auc_mean_steps",
    "steps_to_level",
    "final_success",
    "final_episode_length",
    "recovery_episodes",
    "drift_ratio",
    "drift_limit_ratio",
    "drift_excess",
    "optimum_ratio",
}


def _change_points(spec: dict, n_episodes: int) -> list[int]:
    s = spec["schedule"]
    if s["kind"] != "reversal":
        return []
    return list(range(s["every"], n_episodes, s["every"]))


def curve_metrics(spec: dict, runs: list[list[dict]], base, refs: dict) -> dict:
    """Per-seed metrics of one learner's curves, aggregated over seeds (median, min, max)."""
    per_seed: dict[str, list] = {k: [] for k in CURVE_METRICS}
    recov_by_cp: dict[int, list] = {}
    for i, rows in enumerate(runs):
        frac = spec["final_fraction"]
        per_seed["final_mean_steps"].append(M.final_level(rows, frac))
        per_seed["auc_mean_steps"].append(M.area_under_curve(rows))
        at = spec.get("level_at_steps")
        if at is not None:  # the level at a common budget: learners compared at equal steps
            upto = [r for r in rows if r["learning_steps"] <= at]
            reached = rows[-1]["learning_steps"] >= at
            per_seed["level_at_steps"].append(M.final_level(upto, frac) if reached else None)
        per_seed["steps_to_level"].append(M.steps_to_level(rows, spec["level"]))
        per_seed["final_success"].append(M.final_level(rows, frac, y="success"))
        tail = [r for r in rows if r["learning_steps"] >= rows[-1]["learning_steps"] * (1 - frac)]
        ep = tail[-1]["episodes"] - tail[0]["episodes"]
        per_seed["final_episode_length"].append(
            (tail[-1]["learning_steps"] - tail[0]["learning_steps"]) / ep if ep > 0 else None
        )
        opt = refs.get("optimum", {}).get("mean_at_a0")
        per_seed["optimum_ratio"].append(per_seed["final_mean_steps"][-1] / opt if opt else None)
        cps = _change_points(spec, rows[-1]["episodes"])
        if cps:
            rec = M.recovery_after_changes(rows, cps)
            for r in rec:
                recov_by_cp.setdefault(r["episode"], []).append(r)
            vals = [r["recovery_episodes"] for r in rec]
            per_seed["recovery_episodes"].append(
                None if (not vals or any(v is None for v in vals)) else max(vals)
            )
        if base:
            seeds = sorted(base)
            b = base[seeds[i]] if i < len(seeds) else None
            ratio = M.drift_ratio(rows, b, spec["drift_from_episode"]) if b else None
            per_seed["drift_ratio"].append(ratio)
            # the loss the physical limit itself has under this seed's drift: the optimum
            # at A_t, time-averaged the same way, over the optimum at A0
            opt = refs.get("optimum")
            if opt and ratio is not None:
                amps = refs["amplitudes"]
                limit = [
                    dict(r, mean_steps=float(np.interp(abs(r["amplitude"]), amps, opt["mean"])))
                    for r in rows
                ]
                flat = [dict(r, mean_steps=opt["mean_at_a0"]) for r in rows]
                lr = M.drift_ratio(limit, flat, spec["drift_from_episode"])
                per_seed["drift_limit_ratio"].append(lr)
                per_seed["drift_excess"].append(ratio / lr)
    out = {k: M.aggregate(v) for k, v in per_seed.items() if v}
    out["per_seed"] = {k: v for k, v in per_seed.items() if v}
    if recov_by_cp:
        out["recovery"] = [
            {
                "episode": cp,
                "recovery_episodes": M.aggregate([r["recovery_episodes"] for r in rs]),
                "level_before": M.aggregate([r["level_before"] for r in rs]),
                "worst_after": M.aggregate([r["worst_after"] for r in rs]),
                "resolution_episodes": max((r["resolution_episodes"] or 0) for r in rs),
            }
            for cp, rs in sorted(recov_by_cp.items())
        ]
    out["learning_steps"] = M.aggregate([r[-1]["learning_steps"] for r in runs])
    out["episodes"] = M.aggregate([r[-1]["episodes"] for r in runs])
    return out


def reference_amplitudes(spec: dict) -> list[float]:
    s = spec["schedule"]
    if spec["optimum"]["amplitudes"]:
        return sorted(spec["optimum"]["amplitudes"])
    a0 = abs(float(s.get("a0", 1.0)))
    if s["kind"] == "drift":
        return [a0 * (1 + s["depth"] * f) for f in (-1.0, -0.5, 0.0, 0.5, 1.0)]
    return [a0]  # reversal: the action set is symmetric, the optimum at -A is that at A


def references(spec: dict) -> dict:
    """The optimum (value iteration, cached) and the velocity heuristic, at each reference
    amplitude; empty for worlds without them."""
    from navbot.evaluation import evaluate_policy
    from navbot.worlds import make_world, velocity_heuristic

    if spec["world"] not in ("mountain-car",):
        return {}
    amps = reference_amplitudes(spec)
    a0 = abs(float(spec["schedule"].get("a0", 1.0)))
    out: dict = {"amplitudes": amps}
    heur = []
    for a in amps:
        w = make_world(spec["world"], **{**spec["world_options"], "amplitude": a})
        heur.append(
            evaluate_policy(
                w, velocity_heuristic(w), n_grid=spec["eval_grid"], cap=spec["eval_cap"]
            ).mean
        )
    out["heuristic"] = {"name": "velocity heuristic", "mean": heur}
    out["heuristic"]["mean_at_a0"] = float(np.interp(a0, amps, heur))
    if spec["optimum"]["enabled"]:
        from navbot.optimum import optimum_for

        g = spec["optimum"]["grid"]
        means = []
        for a in amps:
            w = make_world(spec["world"], **{**spec["world_options"], "amplitude": a})
            summary, _ = optimum_for(
                w, np.arange(3), shape=(g, g), n_grid=spec["eval_grid"], cap=spec["eval_cap"]
            )
            means.append(float(summary["mean"]))
        out["optimum"] = {"grid": g, "mean": means, "mean_at_a0": float(np.interp(a0, amps, means))}
    return out
