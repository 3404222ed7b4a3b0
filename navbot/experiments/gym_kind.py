"""The scenario kind ``"gym"``: NavBrain on a Gymnasium task, seeds x learner configs.

Keys (besides the common ones of ``navbot.experiments.scenario``)::

    env = "Acrobot-v1"        # a registered Gymnasium id
    steps = 50000             # env steps per seed
    seeds = 10                # a count, or an array of seeds
    eval_every = 5000         # env steps between greedy evaluations
    eval_episodes = 100       # seeded episodes per evaluation (the same ones every time)
    threshold = -100.0        # solve level; required when the env spec has none
    floor_steps = 30000       # "solved within": a seed holds the floor when it reaches the
                              # threshold by then and every later evaluation stays there
    obs_bounds = "auto"       # optional: "auto" or [[low...], [high...]] (null keeps a bound)
    [learners.<label>]        # learner (default case-based) and config (default {})

Metrics per label (median over seeds): ``steps_to_solve`` (first evaluation at or above
the threshold), ``stable_from`` (steps from which every later evaluation stays there),
``held`` (1 when the seed holds the floor, else 0; its ``per_seed`` list counts the seeds),
``best_return``, ``final_return``, ``tail_return`` (mean over the second half), ``items``
(cases at the end) and ``cpu_seconds``. Plots: ``gym.png`` (median and range of the greedy
return) and ``weights.png`` (the first seed's learned distance weights, when they moved).

``navbot gym ENV_ID`` runs the same kind: ``command_tasks`` builds its tasks (the whole
brain config, the solve threshold and ``stop_when_solved`` in each), ``execute`` returns
the whole ``GymRun`` for them, and the command writes its own folder layout.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

from navbot.config import setting
from navbot.experiments.harness import RunKind, ok_records_by_label

# bounds a typo cannot exceed: 10^8 environment steps, 10^4 evaluation episodes
MAX_STEPS = 100_000_000
MAX_EPISODES = 10_000

GYM_KEYS = {
    "env", "steps", "seeds", "eval_every", "eval_episodes", "threshold", "floor_steps",
    "obs_bounds", "learners",
}  # fmt: skip
GYM_METRICS = {
    "steps_to_solve", "stable_from", "held", "best_return", "final_return", "tail_return",
    "items", "cpu_seconds",
}  # fmt: skip


@dataclass(frozen=True)
class GymSettings:
    """The gym kind's scalar keys (``obs_bounds`` is checked by hand: "auto" or two arrays)."""

    env: str
    """a registered Gymnasium id"""
    steps: int = setting(lo=1, hi=MAX_STEPS)
    """env steps per seed"""
    eval_every: int = setting(5000, lo=1, hi=MAX_STEPS)
    """env steps between greedy evaluations"""
    eval_episodes: int = setting(100, lo=1, hi=MAX_EPISODES)
    """seeded episodes per evaluation"""
    threshold: float | None = None
    """solve level (None: the env spec's reward_threshold)"""
    floor_steps: int | None = setting(None, lo=1, hi=MAX_STEPS)
    """"solved within" budget of ``held`` (None: steps)"""


_GYM_TABLES = {"seeds", "obs_bounds", "learners"}


class GymKind(RunKind):
    """``kind = "gym"``: ``train_gym`` runs (learners x seeds), metrics over seeds, plots."""

    metrics = GYM_METRICS

    def parse(self, raw: dict, ctx) -> tuple[dict, list[str]]:
        from navbot.experiments.scenario import check_config
        from navbot.learners import LEARNERS

        ctx.only(raw, "", GYM_KEYS)
        top = ctx.read(GymSettings, {k: v for k, v in raw.items() if k not in _GYM_TABLES}, "")
        env = top.env
        try:
            import gymnasium

            import navbot.gym  # noqa: F401  (registers navbot/... ids)

            spec = gymnasium.spec(env)
        except ImportError:
            ctx.fail("env", "a Gymnasium id (install the extra: pip install navbot[gym])", env)
        except Exception:
            ctx.fail("env", 'a registered Gymnasium id, e.g. "CartPole-v1"', env)
        seeds = ctx.seeds(raw)
        threshold = top.threshold if top.threshold is not None else spec.reward_threshold
        if threshold is None:
            ctx.fail("threshold", f"a number ({env} has no reward_threshold in its spec)", None)
        bounds = raw.get("obs_bounds")
        pair = isinstance(bounds, list) and len(bounds) == 2
        if (
            bounds is not None
            and bounds != "auto"
            and not (pair and all(isinstance(b, list) for b in bounds))
        ):
            ctx.fail("obs_bounds", '"auto" or [[low...], [high...]]', bounds)
        base = {
            **dataclasses.asdict(top),
            "threshold": float(threshold),
            "floor_steps": top.steps if top.floor_steps is None else top.floor_steps,
            "obs_bounds": bounds,
        }
        learners_raw = raw.get("learners", {"case-based": {}})
        if not isinstance(learners_raw, dict) or not learners_raw:
            ctx.fail("learners", "a table of learners, e.g. [learners.case-based]", learners_raw)
        learners = {}
        for label, lt in learners_raw.items():
            w = f"learners.{label}"
            if not isinstance(lt, dict):
                ctx.fail(w, "a table (learner, config)", lt)
            ctx.only(lt, w, {"learner", "config"})
            name = lt.get("learner", "case-based" if label not in LEARNERS else label)
            if not isinstance(name, str) or name not in LEARNERS:
                ctx.fail(f"{w}.learner", f"a learner in {sorted(LEARNERS)}", name)
            config = check_config(ctx, LEARNERS[name][1], lt.get("config", {}), f"{w}.config", name)
            learners[label] = {"learner": name, "config": config}
        return {**base, "seeds": seeds, "learners": learners}, list(learners)

    def tasks(self, scenario) -> list[tuple[str, dict]]:
        spec = scenario.spec
        out = []
        for label, lt in spec["learners"].items():
            for seed in spec["seeds"]:
                task = {
                    "kind": "gym", "run": label, "label": label, "seed": seed,
                    "gym": {k: v for k, v in spec.items() if k not in ("learners", "seeds")},
                    "learner": lt["learner"], "config": lt["config"],
                }  # fmt: skip
                out.append((f"{label}-seed{seed}", task))
        return out

    def execute(self, task: dict, report: Callable[[float], None]) -> dict:
        from navbot.gym_brain import default_config

        if "brain" in task:  # a task of ``navbot gym``
            return _execute_command(task, report)
        g = task["gym"]
        cfg = default_config(g["env"])
        if task["learner"] != cfg["learner"]:
            cfg = {"learner": task["learner"], "learner_config": {}}
        cfg["learner_config"].update(task["config"])
        run = _train(task, cfg, report)
        return {"curve": run.curve, "geometry": run.geometry, "cpu_seconds": run.cpu_seconds}

    def write_result(self, run_dir, task_id: str, task: dict, value: dict) -> dict:
        from navbot.io import atomic_write_bytes

        csv = f"curves/{task_id}.csv"
        atomic_write_bytes(run_dir / csv, curve_csv(value["curve"]))
        return {"csv": csv, **value}

    def report(self, scenario, run_dir, records: list[dict], make_plots: bool = True) -> dict:
        from navbot.experiments import metrics as M

        spec = scenario.spec
        thr = spec["threshold"]
        per = ok_records_by_label(records, "curve")
        metrics = {}
        for label in scenario.labels:
            recs = sorted(per.get(label, []), key=lambda r: r["seed"])
            if not recs:
                continue
            vals: dict[str, list] = {m: [] for m in GYM_METRICS}
            for r in recs:
                seed_m = curve_metrics(r["curve"], thr, spec["floor_steps"])
                for k, v in seed_m.items():
                    vals[k].append(v)
                vals["items"].append(r["curve"][-1]["items"])
                vals["cpu_seconds"].append(round(r["cpu_seconds"], 2))
            metrics[label] = {k: M.aggregate(v) for k, v in vals.items()}
            metrics[label]["per_seed"] = vals
        plots = _plot(scenario, run_dir, per) if make_plots and per else []
        return {"metrics": metrics, "plots": plots}


def curve_metrics(curve: list[dict], threshold: float, floor_steps: int) -> dict:
    """One seed's metrics from its evaluation rows (``env_steps``, ``mean_return``)."""
    rets = [r["mean_return"] for r in curve]
    first = next((r["env_steps"] for r in curve if r["mean_return"] >= threshold), None)
    stable = None
    for r in reversed(curve):
        if r["mean_return"] < threshold:
            break
        stable = r["env_steps"]
    end = curve[-1]["env_steps"]
    tail = [r["mean_return"] for r in curve if r["env_steps"] >= end / 2] or rets[-1:]
    held = first is not None and first <= floor_steps and stable is not None and stable <= first
    return {
        "steps_to_solve": first,
        "stable_from": stable,
        "held": 1 if held else 0,
        "best_return": max(rets),
        "final_return": rets[-1],
        "tail_return": sum(tail) / len(tail),
    }


class _Report:
    """``train_gym``'s progress, as the fraction of the task done."""

    def __init__(self, report: Callable[[float], None], steps: int):
        self.report, self.steps = report, steps

    def update(self, t, **_kw) -> None:
        self.report(t / self.steps)


def _train(task: dict, cfg: dict, report: Callable[[float], None], **options):
    from navbot.gym_brain import train_gym

    g = task["gym"]
    return train_gym(
        g["env"], g["steps"], seed=task["seed"], eval_every=g["eval_every"],
        eval_episodes=g["eval_episodes"], config=cfg, obs_bounds=g["obs_bounds"],
        progress=_Report(report, g["steps"]), **options,
    )  # fmt: skip


# -- navbot gym ENV_ID -------------------------------------------------------------------------
def command_tasks(
    env_id: str,
    seeds: list[int],
    *,
    steps: int,
    eval_every: int,
    eval_episodes: int,
    brain: dict,
    obs_bounds,
    threshold: float | None,
    stop_when_solved: bool,
) -> list[tuple[str, dict]]:
    """The tasks of ``navbot gym``: one a seed, each with the whole brain config."""
    gym = {
        "env": env_id, "steps": steps, "eval_every": eval_every, "eval_episodes": eval_episodes,
        "obs_bounds": obs_bounds, "threshold": threshold, "stop_when_solved": stop_when_solved,
    }  # fmt: skip
    return [
        (
            f"seed{s}",
            {
                "kind": "gym",
                "run": f"seed{s}",
                "label": brain["learner"],
                "seed": s,
                "gym": gym,
                "brain": brain,
            },
        )  # fmt: skip
        for s in seeds
    ]


def _execute_command(task: dict, report: Callable[[float], None]) -> dict:
    import copy
    import dataclasses
    import time

    g = task["gym"]
    t0 = time.perf_counter()
    run = _train(
        task,
        copy.deepcopy(task["brain"]),
        report,
        stop_when_solved=g["stop_when_solved"],
        threshold=g["threshold"],
    )
    return {"run": dataclasses.asdict(run), "wall_seconds": time.perf_counter() - t0}


# -- curve files -------------------------------------------------------------------------------
_INT_FIELDS = {"env_steps", "episodes", "items"}


def curve_csv(rows: list[dict], lineterminator: str = "\n") -> bytes:
    """A curve as CSV (the columns of ``CURVE_FIELDS``). ``navbot gym`` writes "\r\n"
    line ends (the csv module's), scenario runs "\n": each kind's files stay as they were."""
    import csv
    import io

    from navbot.gym_brain import CURVE_FIELDS

    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=list(CURVE_FIELDS), lineterminator=lineterminator)
    wr.writeheader()
    for r in rows:
        wr.writerow({k: r[k] for k in CURVE_FIELDS})
    return buf.getvalue().encode()


def read_curve_csv(path) -> list[dict]:
    """The rows ``curve_csv`` wrote, with their types (floats are written exactly)."""
    import csv

    with open(path, newline="") as f:
        return [
            {k: int(v) if k in _INT_FIELDS else float(v) for k, v in row.items()}
            for row in csv.DictReader(f)
        ]


def plot_weights(path, geometry: list[dict], title: str):
    """The case base's distance weights (and Delta_s) over env steps; None if constant."""
    import numpy as np

    W = np.array([g["state_weights"] for g in geometry], dtype=float)
    D = np.array([g["delta_s"] for g in geometry], dtype=float)
    if np.all(W == W[0]) and np.all(D == D[0]):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = [g["env_steps"] for g in geometry]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for t in range(W.shape[1]):
        ax.plot(xs, W[:, t], marker="o", ms=3, label=f"input {t}")
    ax.set_yscale("log")
    ax.set_xlabel("env steps")
    ax.set_title("learned distance weights w_t")
    ax.legend(fontsize=8)
    bx.plot(xs, D, marker="o", ms=3)
    bx.set_xlabel("env steps")
    bx.set_title("density threshold Delta_s")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _plot(scenario, run_dir, per: dict[str, list[dict]]) -> list[str]:
    from navbot.plots import plot_curves

    spec = scenario.spec
    plot_curves(
        run_dir / "gym.png",
        {label: [r["curve"] for r in recs] for label, recs in per.items()},
        title=f"{scenario.name}: {spec['env']}, greedy mean return",
        x="env_steps",
        y="mean_return",
        references={"threshold": spec["threshold"]},
    )
    out = ["gym.png"]
    first = next(iter(per.values()))[0]
    if first.get("geometry") and plot_weights(
        run_dir / "weights.png", first["geometry"], f"{spec['env']} seed {first['seed']}"
    ):
        out.append("weights.png")
    return out


GYM = GymKind()
