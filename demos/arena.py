"""Watch bots learn to navigate the arena live, all ticking one NavBrain.

    python demos/arena.py                      # a window; click: new goal for the nearest bot
                                               # o: toggle an obstacle / door, a: A*+steering
    python demos/arena.py --layout ice         # ice, slopes, currents, rink: the route
    python demos/arena.py --layout rink --body car   # waypoint is on (green) for these
    python demos/arena.py --headless --seconds 60 --png runs/arena.png --gif runs/arena.gif

Keys: ``o`` toggles the next obstacle (a door in ``rooms``, a pillar in ``pillars``), ``a``
switches between the learned policy and the A*+steering baseline, ``g`` greedy/exploring,
``i`` turns the ground to ice (and back), ``e`` weakens the engine by 40 % (and back),
``c`` reverses the conveyor belts, ``esc`` quits. ``--seconds`` is simulated time; headless
runs never sleep.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def _args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    layouts = ["open", "pillars", "rooms", "ice", "slopes", "currents", "rink"]
    ap.add_argument("--layout", default="pillars", choices=layouts)
    ap.add_argument("--body", default="disc", choices=["disc", "car"], help="bot body")
    ap.add_argument("--bots", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hint", action="store_true", help="route waypoint (on for terrain)")
    ap.add_argument("--headless", action="store_true", help="no window, no sleeping")
    ap.add_argument("--seconds", type=float, default=0.0, help="stop after N simulated s")
    ap.add_argument("--png", default=None, help="save the last frame as PNG")
    ap.add_argument("--gif", default=None, help="save a GIF of the run (headless)")
    ap.add_argument("--brain", default=None, help="load/save the brain at this .npz path")
    args = ap.parse_args(argv)
    if args.bots < 1:
        ap.error("--bots must be >= 1")
    if args.gif and args.seconds <= 0:
        ap.error("--gif needs --seconds")
    return args


def _build(args):
    """The arena and the brain, with the scenarios' settings (scenarios/arena-*.toml)."""
    from navbot.brain import NavBrain
    from navbot.worlds.arena import Arena

    terrain = args.layout in ("ice", "slopes", "currents", "rink") or args.body == "car"
    extra = {"slopes": ["slope", "ahead"], "currents": ["current"]}.get(args.layout, ["grip"])
    cfg = {
        "layout": args.layout,
        "n_bots": args.bots,
        "route_hint": args.hint or terrain,
        "reward_collision": -4.0,
        "body": args.body,
        "extra_obs": extra if terrain else [],
    }
    learner = {"tau_s": 0.6, "delta_s": 0.3, "sigma_s": 0.3, "action_bins": 5, "index": "brute"}
    learner["gamma"] = 0.9
    if terrain:  # the hierarchical controller: the taut route waypoint, learned options
        cfg |= {"hint_sight": 3.0, "control": "options", "reward_collision": -10.0}
        cfg |= {"options": ["arrive", "chase", "ease", "corner"], "option_cost": 0.1}
        if args.body == "car":  # the shield guards discs only
            cfg["options"] = ["arrive", "chase", "corner", "ease"]
        else:
            cfg["shield"] = True
        learner |= {"gamma": 0.95, "sigma_a": 0.05}
    world = Arena(cfg, seed=args.seed)
    if args.brain and os.path.exists(args.brain):
        return world, NavBrain.load(args.brain)
    spec = {"learner": "case-based", "learner_config": learner}
    return world, NavBrain(world.observation_space, world.action_space, spec, seed=args.seed)


def _on_key(key, world, view, state: dict) -> None:
    """o: toggle a door/pillar, a: A* or learner, g: greedy, i: ice, e: engine, c: currents."""
    import pygame

    if key == pygame.K_o and state["toggles"]:
        name = state["toggles"][state["k_toggle"] % len(state["toggles"])]
        state["k_toggle"] += 1
        world.toggle(name)
        view.status = f"toggled {name}"
    elif key == pygame.K_a:
        state["astar"] = not state["astar"]
        view.status = "A*+steering" if state["astar"] else "learned policy"
    elif key == pygame.K_g:
        state["explore"] = not state["explore"]
        view.status = "exploring" if state["explore"] else "greedy"
    elif key == pygame.K_i:
        ice = (world.layout.get("terrain") or {}).get("surface") == "ice"
        world.set_surface("ground" if ice else "ice")
        view.status = "ground" if ice else "ice!"
    elif key == pygame.K_e:
        world.set_engine(1.0 if world.terrain.engine < 1.0 else 0.6)
        view.status = f"engine {world.terrain.engine:.0%}"
    elif key == pygame.K_c:
        for cz in world.terrain.spec["currents"]:
            world.set_current(cz["name"])
        view.status = "currents reversed"


def _events(world, view, state: dict) -> None:
    import pygame

    for ev in pygame.event.get():
        if ev.type == pygame.QUIT or (ev.type == pygame.KEYDOWN and ev.key == pygame.K_ESCAPE):
            view.view.closed = True
        elif ev.type == pygame.MOUSEBUTTONDOWN:
            p = view.to_world(ev.pos)
            i = int(np.argmin(np.hypot(*(world.positions() - p).T)))
            try:
                world.set_goal(i, p)
                view.status = f"new goal for bot {i}"
            except ValueError as exc:
                view.status = str(exc)[:60]
        elif ev.type == pygame.KEYDOWN:
            _on_key(ev.key, world, view, state)


def _finish(args, world, view, brain, frames, gif_fps) -> None:
    if args.png:
        view.save_png(args.png)
        print(f"wrote {args.png}")
    if args.gif and frames:
        from navbot.render.view import save_gif

        save_gif(frames, args.gif, fps=gif_fps)
        print(f"wrote {args.gif} ({len(frames)} frames)")
    if args.brain:
        brain.save(args.brain)
    reached = sum(r["reached"] for r in world.records)
    print(
        f"{world.time:.1f} simulated s, {args.bots} bots: {reached}/{len(world.records)} goals "
        f"reached, {brain.stats().get('cases')} cases"
    )
    view.close()


def main(argv=None) -> int:
    args = _args(argv)
    if args.headless:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    from navbot.planning.steering import AStarSteering
    from navbot.render.arena_view import ArenaView

    world, brain = _build(args)
    mode = "rgb_array" if args.headless else "human"
    view = ArenaView(world, render_mode=mode, fps=60, keep_frames=False)
    toggles = [d["name"] for d in world.layout["doors"]] or [
        c["name"] for c in world.layout["circles"]
    ]
    state = {"toggles": toggles, "k_toggle": 0, "astar": False, "explore": True}
    planner = AStarSteering(world)
    ids = list(range(args.bots))
    obs = world.observe()
    frames: list = []
    steps = int(args.seconds / world.control_dt) if args.seconds > 0 else None
    keep_gif, gif_fps = (lambda t: False), 0
    if args.gif:  # clips from the start, middle and end, at the simulation's own speed
        from navbot.render.view import gif_clips

        keep_gif, gif_fps = gif_clips(steps, world.control_dt)
    t = 0
    while steps is None or t < steps:
        if not args.headless:
            _events(world, view, state)
            if view.closed:
                break
        if state["astar"]:
            obs, *_ = world.step(planner.actions())
        else:
            acts = brain.act_batch(obs, agent_ids=ids, explore=state["explore"])
            obs, r, term, trunc, info = world.step(acts)
            brain.reward_batch(
                r, terminal=term, truncated=trunc & ~term, agent_ids=ids,
                final_obs=info["final_obs"],
            )  # fmt: skip
        view.track()
        if not args.headless:
            view.render()
        elif args.gif and keep_gif(t):
            frames.append(view.render())
        t += 1
    _finish(args, world, view, brain, frames, gif_fps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
