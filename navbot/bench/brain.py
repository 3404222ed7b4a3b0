"""NavBrain tick cost: act+reward at 1e3..1e5 cases, ratio to tabular, batch throughput.

One Mountain-Car bot ticks a NavBrain (``act`` then ``reward``; the world step is not
timed) whose case base was filled by bulk insertion with ``N`` cases uniform over the
state box. So that ``N`` changes the number of cases and not the work per query, the
activation radius shrinks with the density: ``tau_s = tau0 * sqrt(1000 / N)`` (2-D),
``Delta_s = 0.3 tau_s``, ``sigma_s = 0.5 tau_s``, about ``pi tau0^2 1000`` = 31 active
cases a query at every size. ``--fixed-radius`` keeps the default radius instead (then
the active set grows with ``N``). All configurations run round-robin in chunks, so load
from other processes hits them alike; figures are medians of wall time over ticks (a
tick of microseconds is rarely preempted). The batch figures, calls of milliseconds, count
this thread's CPU time instead. Also printed:
the same ticks on the bare learner (NavBrain's own overhead), batch greedy throughput,
a 500-bot batch tick (bots spread over the box: scattered queries, unlike one bot's
trajectory), and bytes per case (allocated arrays, spare capacity included).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("--ticks", type=int, default=20000, help="timed ticks per configuration")
    p.add_argument("--rounds", type=int, default=10, help="round-robin chunks per configuration")
    p.add_argument("--sizes", default="1000,10000,100000", help="case-base sizes, comma-separated")
    p.add_argument("--tau0", type=float, default=0.1, help="tau_s at 1000 cases")
    p.add_argument("--fixed-radius", action="store_true", help="same tau_s at every size")
    p.add_argument("--batch", type=int, default=10000, help="states per batch greedy call")
    p.add_argument("--bots", type=int, default=500, help="bots in the batch tick")
    p.add_argument(
        "--tile-train",
        type=int,
        default=20000,
        help="learning ticks of the tile-coding brain before timing (its tick depends on "
        "the episode length through its live traces; default 20000)",
    )
    p.add_argument(
        "--preset",
        default="model-free",
        help='case-based preset of the main rows (issue 11\'s floor: "model-free"; "" for the '
        "config dataclass's field defaults)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")


def _case_config(n: int, tau0: float, fixed: bool) -> dict:
    tau = tau0 if fixed else tau0 * math.sqrt(1000.0 / n)
    return {"tau_s": tau, "delta_s": 0.3 * tau, "sigma_s": 0.5 * tau}


class _Bot:
    """One Mountain-Car bot ticking a brain (or a bare learner), timing only the brain."""

    def __init__(self, target, world, seed: int, bare: bool):
        self.target, self.world, self.bare = target, world, bare
        self.obs = world.reset(seed=seed)[0]
        self.prev = None  # bare learner: the pending (s, a, r)

    def run(self, ticks: int) -> np.ndarray:
        pc = time.perf_counter_ns
        out = np.empty(ticks, dtype=np.int64)
        world, obs = self.world, self.obs
        if self.bare:
            learner, prev = self.target, self.prev
            fused = getattr(learner, "learn_act", None)  # as NavBrain ticks it
            for t in range(ticks):
                t0 = pc()
                if prev is None:
                    a = learner.act(obs, True)
                elif fused is not None:
                    a = fused(prev[0], prev[1], prev[2], obs, True)
                else:
                    learner.learn(prev[0], prev[1], prev[2], obs, False)
                    a = learner.act(obs, True)
                t1 = pc()
                nxt, r, term, trunc, _ = world.step(a)
                t2 = pc()
                if term:
                    learner.learn(obs, a, r, obs, True)
                    prev = None
                elif trunc:
                    learner.learn(obs, a, r, nxt, False)
                    prev = None
                else:
                    prev = (obs, a, r)
                t3 = pc()
                out[t] = t1 - t0 + t3 - t2
                obs = world.reset()[0] if term or trunc else nxt
            self.prev = prev
        else:
            brain = self.target
            for t in range(ticks):
                t0 = pc()
                a = brain.act(obs)
                t1 = pc()
                nxt, r, term, trunc, _ = world.step(a)
                t2 = pc()
                brain.reward(r, terminal=term, truncated=trunc, final_obs=nxt if trunc else None)
                t3 = pc()
                out[t] = t1 - t0 + t3 - t2
                obs = world.reset()[0] if term or trunc else nxt
        self.obs = obs
        return out


class _Jumper:
    """One bot that jumps to a random stored case every tick: scattered memory access.

    Each observation lies within ``Delta_s / 4`` of a case centre, so no case is added and
    the case base keeps its size.
    """

    def __init__(self, brain, centres: np.ndarray, seed: int):
        self.brain, self.centres = brain, centres
        self.rng = np.random.default_rng(seed)
        box = brain.observation_space
        self.low, self.high = box.low, box.high
        self.jitter = 0.25 * brain.learner.cases.delta_s * box.span / math.sqrt(box.dim)

    def run(self, ticks: int) -> np.ndarray:
        pc = time.perf_counter_ns
        c = self.centres[self.rng.integers(len(self.centres), size=ticks)]
        obs = c + self.rng.uniform(-1.0, 1.0, size=c.shape) * self.jitter
        obs = np.clip(obs, self.low, self.high)
        out = np.empty(ticks, dtype=np.int64)
        brain = self.brain
        for t in range(ticks):
            o = obs[t]
            t0 = pc()
            brain.act(o)
            t1 = pc()
            t2 = pc()  # two intervals, as in _Bot, so the same timer correction applies
            brain.reward(-1.0)
            out[t] = t1 - t0 + pc() - t2
        return out


def _filled_brain(n: int, args, rng, preset: str = ""):
    from navbot.brain import NavBrain
    from navbot.worlds import MountainCar

    box = MountainCar.observation_space
    lc = {**_case_config(n, args.tau0, args.fixed_radius), "preset": preset}
    cfg = {"learner": "case-based", "learner_config": lc}
    brain = NavBrain(box, {"n": 3}, cfg, seed=args.seed)
    states = rng.uniform(box.low, box.high, size=(n, box.dim))
    brain.learner.cases.add_cases(states, rng.uniform(-60.0, 0.0, size=(n, 3)))
    return brain, states


class _NullLearner:
    """A learner that does nothing: what is left of a tick is NavBrain's own cost."""

    name = "null"

    def act(self, state, explore=True):
        return 1

    def learn(self, *transition):
        return 0.0

    def end_episode(self):
        pass

    def act_batch(self, states, explore=True):
        return np.ones(len(states), dtype=np.int64)

    def greedy_actions(self, states):
        return np.ones(len(states), dtype=np.int64)


def _own_cost_us(ticks: int, bots: int) -> tuple[float, float]:
    """NavBrain's own CPU time per act+reward tick, and per bot in a batch tick."""
    from navbot.brain import NavBrain
    from navbot.worlds import MountainCar

    box = MountainCar.observation_space
    brain = NavBrain(box, {"n": 3}, {"learner": "tabular"})
    brain.learner = _NullLearner()
    obs = np.array([-0.5, 0.01])
    t0 = time.thread_time()
    for _ in range(ticks):
        brain.act(obs)
        brain.reward(-1.0)
    single = (time.thread_time() - t0) / ticks
    X = np.random.default_rng(0).uniform(box.low, box.high, size=(bots, box.dim))
    R, ids = np.full(bots, -1.0), list(range(bots))
    reps = max(1, ticks // bots)
    t0 = time.thread_time()
    for _ in range(reps):
        brain.act_batch(X, agent_ids=ids)
        brain.reward_batch(R, agent_ids=ids)
    batch = (time.thread_time() - t0) / (reps * bots)
    return 1e6 * single, 1e6 * batch


def _timer_ns(n: int = 20000) -> float:
    """Median of an empty ``perf_counter_ns`` interval."""
    pc = time.perf_counter_ns
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        t0 = pc()
        out[i] = pc() - t0
    return float(np.median(out))


def _throughput(fn, X, reps: int = 5) -> float:
    # calls of milliseconds get preempted on a loaded machine: count this thread's CPU time
    times = []
    for _ in range(reps):
        t0 = time.thread_time()
        fn(X)
        times.append(time.thread_time() - t0)
    return len(X) / float(np.median(times))


def _batch_tick_us(brain, world, bots: int, ticks: int, rng) -> float:
    """Median CPU time of act_batch + reward_batch for ``bots`` bots, per bot."""
    box = world.observation_space
    S = rng.uniform(box.low, box.high, size=(bots, box.dim))
    R = np.full(bots, -1.0)
    times = []
    for _ in range(ticks):
        t0 = time.thread_time()
        A = brain.act_batch(S)
        t1 = time.thread_time()
        S2, term = world.batch_step(S, A)  # not timed
        t2 = time.thread_time()
        brain.reward_batch(R, terminal=term)
        times.append(t1 - t0 + time.thread_time() - t2)
        S = np.where(term[:, None], rng.uniform(box.low, box.high, size=S.shape), S2)
    return 1e6 * float(np.median(times)) / bots


def _sizes(args) -> list[int]:
    sizes = [int(s) for s in str(args.sizes).split(",") if s.strip()]
    if not sizes or any(n < 1 for n in sizes):
        raise ValueError(f"--sizes must list positive integers, got {args.sizes!r}")
    if args.ticks < args.rounds or args.rounds < 1:
        raise ValueError(f"--ticks ({args.ticks}) must be >= --rounds ({args.rounds}) >= 1")
    return sizes


def _bots(args, sizes: list[int], rng) -> tuple[dict, dict, dict, object]:
    """The timed bots by label, and the case-based, planning and tabular brains they drive."""
    from navbot.brain import NavBrain
    from navbot.learners import LEARNERS
    from navbot.worlds import MountainCar

    box = MountainCar.observation_space
    configs: dict[str, _Bot] = {}
    brains = {}
    for n in sizes:
        brains[n] = _filled_brain(n, args, rng, args.preset)[0]
        configs[f"brain {n}"] = _Bot(brains[n], MountainCar(), args.seed, bare=False)
    n_big, n_small = max(sizes), min(sizes)
    for n in sorted({n_small, n_big}):
        configs[f"scattered {n}"] = _Jumper(*_filled_brain(n, args, rng, args.preset), args.seed)
    planning = {}
    for n in sizes:  # the planning preset's replay budget on the same case base
        planning[n] = _filled_brain(n, args, rng, preset="planning")[0]
        configs[f"planning {n}"] = _Bot(planning[n], MountainCar(), args.seed, bare=False)
    bare = _filled_brain(n_big, args, rng, args.preset)[0].learner
    configs[f"learner {n_big}"] = _Bot(bare, MountainCar(), args.seed, bare=True)
    tab = NavBrain(MountainCar.observation_space, {"n": 3}, {"learner": "tabular"}, args.seed)
    configs["tabular"] = _Bot(tab, MountainCar(), args.seed, bare=False)
    if "tile-coding" in LEARNERS:  # the classical peer: issue 11 compares ticks against it
        tiles = NavBrain(box, {"n": 3}, {"learner": "tile-coding"}, args.seed)
        configs["tile-coding"] = _Bot(tiles, MountainCar(), args.seed, bare=False)
        configs["tile-coding"].run(max(0, args.tile_train))
    return configs, brains, planning, tab


def _median_ticks_us(configs: dict, args) -> tuple[dict[str, float], float, int]:
    """Median tick by label (us, timer overhead off), the timer's overhead (ns), ticks timed."""
    from navbot.brain import NavBrain

    # the brains' background kernel warm-up must be done: until then they run the kernels'
    # plain-Python twins (a cold numba cache once timed tile coding at 114 us a tick)
    NavBrain.warmup()
    for bot in configs.values():  # warm-up: numba compilation, caches
        bot.run(1000)
    chunk = args.ticks // args.rounds
    samples: dict[str, list[np.ndarray]] = {k: [] for k in configs}
    for _ in range(args.rounds):
        for name, bot in configs.items():
            samples[name].append(bot.run(chunk))
    timer = _timer_ns()  # two timed intervals a tick, each holding about one timer call
    med = {
        k: (float(np.median(np.concatenate(v))) - 2 * timer) / 1000.0 for k, v in samples.items()
    }
    return med, timer, chunk * args.rounds


def _report_sizes(res: dict, med: dict, sizes: list[int], brains: dict, rng) -> None:
    from navbot.worlds import MountainCar

    box = MountainCar.observation_space
    for n in sizes:
        st = brains[n].stats()
        cfg = brains[n].learner.config
        probes = rng.uniform(box.low, box.high, size=(200, box.dim))
        active = np.mean([len(brains[n].explain(x)["case_ids"]) for x in probes])
        per_case = st["bytes"] / max(st["cases"], 1)
        vs_tiles = ""
        if "tile-coding" in med:
            res[f"ratio_tile_coding_{n}"] = med[f"brain {n}"] / med["tile-coding"]
            vs_tiles = f", {res[f'ratio_tile_coding_{n}']:.2f}x tile coding"
        print(
            f"  {n:>7} cases (now {st['cases']}, tau_s {cfg.tau_s:.4f}, ~{active:.0f} active): "
            f"{med[f'brain {n}']:7.2f} us   ({med[f'brain {n}'] / med['tabular']:.2f}x tabular"
            f"{vs_tiles})   {per_case:.0f} bytes/case allocated"
        )
        res[f"tick_us_{n}"] = med[f"brain {n}"]
        res[f"ratio_tabular_{n}"] = med[f"brain {n}"] / med["tabular"]
        res[f"active_{n}"] = float(active)
        res[f"bytes_per_case_{n}"] = per_case


def _report_peers(res: dict, med: dict, sizes: list[int], planning: dict, args) -> None:
    """The planning preset, the size ratio, scattered access, tabular, tiles, bare learner."""
    for n in sizes:
        t = med[f"planning {n}"]
        res[f"planning_tick_us_{n}"] = t
        print(
            f"  planning preset ({planning[n].learner.config.replay} replays a tick) at {n} "
            f"cases: {t:7.2f} us   ({t / med[f'brain {n}']:.2f}x the {args.preset or 'main'} tick)"
        )
    lo, hi = min(sizes), max(sizes)
    ratio = med[f"brain {hi}"] / med[f"brain {lo}"]
    res["ratio_big_small"] = ratio
    print(f"  ratio {hi}/{lo} cases: {ratio:.2f} (target <= 2)")
    sc_lo, sc_hi = med[f"scattered {lo}"], med[f"scattered {hi}"]
    res["scattered_tick_us_small"], res["scattered_tick_us_big"] = sc_lo, sc_hi
    print(
        f"  a bot jumping to a random case every tick (scattered memory access): "
        f"{sc_lo:.2f} us at {lo}, {sc_hi:.2f} us at {hi} cases, ratio {sc_hi / sc_lo:.2f}"
    )
    print(f"  tabular (100x100 cells) tick: {med['tabular']:.2f} us")
    if "tile-coding" in med:
        res["tile_coding_tick_us"] = med["tile-coding"]
        print(
            f"  tile-coding Sarsa(lambda) (8 tilings of 8x8, trained {args.tile_train} ticks) "
            f"tick: {med['tile-coding']:.2f} us (issue 11 floor: case-based <= 1.5x this)"
        )
    overhead = med[f"brain {hi}"] - med[f"learner {hi}"]
    print(
        f"  bare case-based learner at {hi} cases (learn_act, no NavBrain): "
        f"{med[f'learner {hi}']:.2f} us; NavBrain's own share {overhead:.2f} us"
    )
    own, own_batch = _own_cost_us(args.ticks, args.bots)
    res["own_cpu_us_tick"], res["own_cpu_us_batch_bot"] = own, own_batch
    print(
        f"  NavBrain alone (no-op learner, CPU time): {own:.2f} us per act+reward tick, "
        f"{own_batch:.2f} us per bot in a {args.bots}-bot batch tick"
    )
    res["tabular_tick_us"] = med["tabular"]
    res["bare_learner_tick_us"] = med[f"learner {hi}"]


def _report_batches(res: dict, sizes: list[int], brains: dict, tab, args, rng) -> None:
    from navbot.worlds import MountainCar

    box = MountainCar.observation_space
    lo, hi = min(sizes), max(sizes)
    X = rng.uniform(box.low, box.high, size=(args.batch, box.dim))
    for n in (lo, hi):
        thr = _throughput(lambda X, b=brains[n]: b.act_batch(X, explore=False), X)
        res[f"greedy_states_per_s_{n}"] = thr
        learner = brains[n].learner
        t0 = time.thread_time()
        for x in X:
            learner.act(x, False)
        one = 1e6 * (time.thread_time() - t0) / len(X)
        res[f"greedy_one_call_us_{n}"] = one
        print(
            f"  batch greedy act_batch({args.batch}) at {n} cases: {thr:,.0f} states/s, "
            f"{1e6 / thr:.2f} us a state; the learner's act(state, explore=False) one call "
            f"at a time: {one:.2f} us a state (CPU time)"
        )
    thr = _throughput(lambda X: tab.act_batch(X, explore=False), X)
    res["greedy_states_per_s_tabular"] = thr
    print(f"  batch greedy act_batch({args.batch}), tabular: {thr:,.0f} states/s (CPU time)")
    for n in (lo, hi):
        bt = _batch_tick_us(brains[n], MountainCar(), args.bots, 100, rng)
        res[f"batch_tick_us_per_bot_{n}"] = bt
        print(
            f"  {args.bots}-bot act_batch + reward_batch at ~{n} cases: {bt:.2f} us CPU per bot "
            f"({bt * args.bots / 1000:.2f} ms per game tick; 60 Hz leaves 16.7 ms)"
        )


#: issue 11's act+reward rows: the planning preset's tick (us) by case count, and the
#: main rows' tick over tile coding's
PLANNING_FLOORS_US = {1000: 40.0, 10000: 60.0}
TILE_RATIO_FLOOR = 1.5


def _report_floors(res: dict, sizes: list[int], args) -> None:
    """The figures issue 11's tick rows name, on one line each, against their floors."""
    cells = [f"{res[f'planning_tick_us_{n}']:.2f} us at {n} cases (floor <= "
             f"{PLANNING_FLOORS_US[n]:g})" for n in sizes if n in PLANNING_FLOORS_US]  # fmt: skip
    if cells:
        print("  issue 11 floor, planning preset at its default budget: " + "; ".join(cells))
    if "tile_coding_tick_us" in res:
        ratios = "; ".join(f"{res[f'ratio_tile_coding_{n}']:.2f}x at {n} cases" for n in sizes)
        print(
            f"  issue 11 floor, {args.preset or 'field-default'} tick / tile coding's (measured "
            f"side by side): {ratios} (floor <= {TILE_RATIO_FLOOR:g}x)"
        )


def run(args) -> int:
    from navbot.io import atomic_write_json
    from navbot.learners import LEARNERS

    if "case-based" not in LEARNERS:
        raise ValueError("the case-based learner is not registered; nothing to benchmark")
    sizes = _sizes(args)
    from navbot.learners.case_based_config import PRESETS

    if args.preset not in ("", *PRESETS):
        raise ValueError(f"--preset must be one of {sorted(PRESETS)} or '', got {args.preset!r}")
    rng = np.random.default_rng(args.seed)
    configs, brains, planning, tab = _bots(args, sizes, rng)
    med, timer, ticks = _median_ticks_us(configs, args)

    res: dict = {"ticks": ticks, "sizes": sizes, "fixed_radius": args.fixed_radius,
                 "preset": args.preset}  # fmt: skip
    print(
        f"NavBrain act+reward tick, Mountain-Car, 3 actions, median of {ticks} "
        f"ticks ({'fixed' if args.fixed_radius else 'density-scaled'} tau_s; case-based "
        f"preset {args.preset or 'none (field defaults)'!r})"
    )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    res["load_average"] = load
    res["timer_ns"] = timer
    print(
        f"  (1-min load average {load:.1f} on {os.cpu_count()} cores; timer overhead "
        f"2 x {timer:.0f} ns subtracted from each tick)"
    )
    _report_sizes(res, med, sizes, brains, rng)
    _report_peers(res, med, sizes, planning, args)
    _report_batches(res, sizes, brains, tab, args, rng)
    _report_floors(res, sizes, args)
    if args.json:
        atomic_write_json(args.json, res)
    return 0
