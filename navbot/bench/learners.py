"""Learning-tick cost and memory of each learner, as ratios to the case-based learner's.

Every learner is trained on Mountain-Car (discrete actions, the paper's learning episodes:
random starts, at most 200 steps) for the same ``--steps`` budget, without evaluations.
Then ``--ticks`` further learning ticks (one ``act`` + one ``learn``; the world's step is
not timed) are timed for all learners side by side, in interleaved blocks, so machine load
affects them alike; the tick is the median over ticks (a tick of microseconds is rarely
preempted, so the median resists load). Memory is the learner's own ``stats()``:
``items`` stored (cases, points, cells) and ``bytes`` of stored values. Ratios are to
"case-based" when it is registered and among the learners.
"""

from __future__ import annotations

import time

import numpy as np

REFERENCE = "case-based"


def add_arguments(p) -> None:
    p.add_argument(
        "--steps",
        type=int,
        default=20_000,
        help="training budget in learning steps before the timing (default 20000, below the "
        "fig2 budget: HEDGER costs ~5-10 ms a step here, so 10^5 steps take too long)",
    )
    p.add_argument("--ticks", type=int, default=2000, help="timed learning ticks per learner")
    p.add_argument(
        "--learners",
        default="",
        help="comma-separated registry names (default: all registered learners)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="also write the table as JSON here")


class _Runner:
    """One learner on its own Mountain-Car, stepping through learning episodes."""

    def __init__(self, name: str, seed: int):
        from navbot.experiments.loop import seeds_for
        from navbot.learners import make_learner
        from navbot.worlds import MountainCar

        self.name = name
        self.world = MountainCar(max_episode_steps=200)
        world_seed, learner_seed = seeds_for(seed)
        self.learner = make_learner(
            name, self.world.observation_space, self.world.action_space, {}, learner_seed
        )
        self.obs, _ = self.world.reset(seed=world_seed)

    def ticks(self, n: int) -> np.ndarray:
        """Run ``n`` ticks; return the ns each spent in the learner (the world not timed)."""
        world, learner = self.world, self.learner
        pc = time.perf_counter_ns
        obs = self.obs
        spent = np.empty(n, dtype=np.int64)
        for i in range(n):
            t0 = pc()
            a = learner.act(obs, explore=True)
            t1 = pc()
            nxt, r, term, trunc, _ = world.step(a)
            t2 = pc()
            learner.learn(obs, a, r, nxt, term)
            if term or trunc:
                learner.end_episode()
            spent[i] = t1 - t0 + pc() - t2
            obs = nxt
            if term or trunc:
                obs, _ = world.reset()
        self.obs = obs
        return spent


def _names(args) -> list[str]:
    from navbot.learners import LEARNERS

    if args.steps < 1 or args.ticks < 1:
        raise ValueError(f"--steps and --ticks must be >= 1, got {args.steps} and {args.ticks}")
    names = [n.strip() for n in args.learners.split(",") if n.strip()] or list(LEARNERS)
    unknown = sorted(set(names) - set(LEARNERS))
    if unknown:
        raise ValueError(f"unknown learner(s) {unknown}; expected some of {sorted(LEARNERS)}")
    return names


def _trained(names: list[str], args) -> tuple[list[_Runner], dict[str, float]]:
    """A runner per learner that fits, trained ``--steps``; and its training seconds."""
    from navbot.progress import Progress

    runners: list[_Runner] = []
    train_s: dict[str, float] = {}
    for name in names:
        try:
            r = _Runner(name, args.seed)
        except ValueError as exc:  # a learner that does not fit discrete Mountain-Car
            print(f"{name}: skipped ({exc})")
            continue
        prog = Progress(args.steps, label=f"train {name}")
        t0 = time.perf_counter()
        block = 1000
        done = 0
        while done < args.steps:
            n = min(block, args.steps - done)
            r.ticks(n)
            done += n
            prog.update(done)
        train_s[name] = time.perf_counter() - t0
        prog.close()
        runners.append(r)
    return runners, train_s


def _rows(runners: list[_Runner], train_s: dict[str, float], ticks: int) -> list[dict]:
    # timed ticks, interleaved in blocks so that load changes hit every learner alike
    spent: dict[str, list[np.ndarray]] = {r.name: [] for r in runners}
    block = max(1, min(200, ticks))
    left = ticks
    while left > 0:
        n = min(block, left)
        for r in runners:
            spent[r.name].append(r.ticks(n))
        left -= n
    rows = []
    for r in runners:
        st = r.learner.stats()
        items = int(st.get("items", 0))
        nbytes = int(st.get("bytes", 0))
        rows.append(
            {
                "learner": r.name,
                "items": items,
                "bytes": nbytes,
                "bytes_per_item": nbytes / items if items else float("nan"),
                "tick_us": float(np.median(np.concatenate(spent[r.name]))) / 1000.0,
                "train_seconds": round(train_s[r.name], 2),
            }
        )
    return rows


def _print_table(rows: list[dict], ref: dict | None, args) -> None:
    print(
        f"Mountain-Car, {args.steps} training steps, then {args.ticks} timed ticks (act+learn) "
        f"per learner, seed {args.seed}"
    )
    head = f"{'learner':<14}{'items':>9}{'bytes':>12}{'B/item':>9}{'tick us':>10}"
    if ref:
        head += f"{'tick x':>9}{'B/item x':>10}{'bytes x':>9}"
    print(head)
    for row in rows:
        line = (
            f"{row['learner']:<14}{row['items']:>9d}{row['bytes']:>12d}"
            f"{row['bytes_per_item']:>9.1f}{row['tick_us']:>10.1f}"
        )
        if ref:
            line += (
                f"{row['tick_us_ratio']:>9.2f}{row['bytes_per_item_ratio']:>10.2f}"
                f"{row['bytes_ratio']:>9.2f}"
            )
        print(line)
    if ref is None:
        print(f"({REFERENCE!r} is not among the learners: no ratios)")
    else:
        print(f"ratios (x) are to {REFERENCE}, measured in this run")
        tiles = next((row for row in rows if row["learner"] == "tile-coding"), None)
        if tiles and tiles["tick_us"]:
            print(
                f"{REFERENCE} tick / tile-coding tick: {ref['tick_us'] / tiles['tick_us']:.2f} "
                "(issue 11 floor for the model-free case-based learner: <= 1.5)"
            )


def run(args) -> int:
    from navbot.io import atomic_write_json

    names = _names(args)
    runners, train_s = _trained(names, args)
    rows = _rows(runners, train_s, args.ticks)
    ref = next((row for row in rows if row["learner"] == REFERENCE), None)
    for row in rows:
        for key in ("tick_us", "bytes_per_item", "bytes"):
            row[f"{key}_ratio"] = row[key] / ref[key] if ref and ref[key] else float("nan")
    _print_table(rows, ref, args)
    if args.out:
        clean = [
            {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()}
            for r in rows
        ]
        atomic_write_json(args.out, {"steps": args.steps, "ticks": args.ticks, "rows": clean})
        print(f"wrote {args.out}")
    return 0
