"""Arena real-time factor: simulated seconds per wall second, N bots ticking one NavBrain.

Physics runs at 60 Hz; each bot decides every ``--control-every`` frames (4: 15 decisions a
second). Printed side by side in one run, per wall second and per CPU second of this
process (the latter is what one free core would give on a shared machine): the world
alone (straight-line policy, no brain), the world with one shared brain learning online
(act_batch + reward_batch every control step), and the same with greedy-only queries.
The target is a factor >= 5 for 100 bots (issue 12).

The brain's learner is the arena scenarios' case-based configuration. ``--index brute``
(the default) scans the case base; ``--index grid`` is the hash grid, which gives the same
active sets and so the same actions and case base (the printed case counts agree), but at
the arena's 8 inputs one query visits many cells and it is about 2x slower.
"""

from __future__ import annotations

import time

import numpy as np

DEFAULT_LEARNER = {
    "tau_s": 0.6,
    "delta_s": 0.3,
    "sigma_s": 0.3,
    "gamma": 0.9,
    "action_bins": 5,
    "index": "brute",
}


#: the recommended hierarchical controller (scenarios/arena-pillars-route.toml)
OPTIONS_WORLD = {"route_hint": True, "hint_sight": 3.0, "control": "options"}
OPTIONS_LEARNER = {**DEFAULT_LEARNER, "gamma": 0.95, "sigma_a": 0.05}
#: the same with the shield (scenarios/arena-ice.toml's world, on the bench's layout)
SHIELD_WORLD = {**OPTIONS_WORLD, "options": ["arrive", "chase", "ease", "corner"],
                "option_cost": 0.1, "shield": True}  # fmt: skip


def add_arguments(p) -> None:
    p.add_argument("--bots", type=int, default=100, help="bots ticking one brain")
    p.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per mode")
    p.add_argument("--control-every", type=int, default=4, help="physics frames per decision")
    p.add_argument("--layout", default="pillars", help="arena layout")
    p.add_argument("--warmup", type=float, default=20.0, help="simulated seconds before timing")
    p.add_argument(
        "--index", default="brute", choices=["brute", "grid"], help="the case base's index"
    )
    p.add_argument(
        "--control",
        default="direct",
        choices=["direct", "options", "shield"],
        help="direct: the learner's action is the velocity command; options: the "
        "hierarchical controller (taut route waypoint, the learner picks an option); shield: "
        "session 5's options (arrive, chase, ease, corner) with the shield under them",
    )


def _run(world, seconds: float, policy) -> tuple[float, float]:
    """(simulated s per wall s, simulated s per CPU s of this process)."""
    steps = max(int(round(seconds / world.decision_dt)), 1)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        policy()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = steps * world.decision_dt
    return sim / wall, sim / max(cpu, 1e-9)


def run(args) -> int:
    from navbot.brain import NavBrain
    from navbot.worlds.arena import Arena

    if args.bots < 1 or args.seconds <= 0 or args.control_every < 1:
        raise ValueError("--bots and --control-every must be >= 1, --seconds > 0")
    cfg = {"layout": args.layout, "n_bots": args.bots, "control_every": args.control_every}
    learner = DEFAULT_LEARNER
    if args.control != "direct":
        world_cfg = OPTIONS_WORLD if args.control == "options" else SHIELD_WORLD
        cfg, learner = {**cfg, **world_cfg}, OPTIONS_LEARNER
    world = Arena(cfg, seed=0)
    brain = NavBrain(
        world.observation_space,
        world.action_space,
        {"learner": "case-based", "learner_config": {**learner, "index": args.index}},
        seed=0,
    )
    chase = np.zeros(args.bots, dtype=np.int64) if args.control != "direct" else None
    ids = list(range(args.bots))
    state = {"obs": world.observe()}

    def learning() -> None:
        acts = brain.act_batch(state["obs"], agent_ids=ids)
        obs, r, term, trunc, info = world.step(acts)
        brain.reward_batch(
            r, terminal=term, truncated=trunc & ~term, agent_ids=ids, final_obs=info["final_obs"]
        )
        state["obs"] = obs

    def greedy() -> None:
        state["obs"] = world.step(brain.act_batch(state["obs"], explore=False))[0]

    def straight() -> None:  # options: option 0 for every bot, the chaser
        world.step(np.tile([1.0, 0.0], (args.bots, 1)) if chase is None else chase)

    _run(world, args.warmup, learning)  # numba compilation, case base grows
    rtf_world = _run(world, args.seconds, straight)
    state["obs"] = world.observe()
    rtf_learn = _run(world, args.seconds, learning)
    rtf_greedy = _run(world, args.seconds, greedy)
    hz = world.config.physics_hz
    print(
        f"arena {args.layout}: {args.bots} bots, physics {hz} Hz, control every "
        f"{args.control_every} frames ({hz / args.control_every:g} decisions/s per bot), "
        f"{args.seconds:g} simulated s per mode, cases {brain.stats().get('cases')}, "
        f"index {args.index}, control {args.control}"
    )
    print("  real-time factor = simulated s / wall s (and / CPU s of this process, which")
    print("  does not count time lost to other processes on a shared machine)")
    for name, (w, c) in (
        ("world alone (straight policy)", rtf_world),
        ("+ shared brain, learning", rtf_learn),
        ("+ shared brain, greedy only", rtf_greedy),
    ):
        print(f"  {name:<32} wall {w:6.2f}   cpu {c:6.2f}")
    print(f"  learning costs {rtf_world[1] / rtf_learn[1]:.2f}x the world alone (CPU time)")
    return 0
