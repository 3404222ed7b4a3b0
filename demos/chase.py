"""Chase: you run with the arrow keys, a NavBrain-driven NPC learns to catch you.

    python demos/chase.py                       # play (esc quits)
    python demos/chase.py --headless --seconds 120   # a scripted evasive player, no window

The NPC's goal follows the player (arena ``goal_mode = "follow"``); each catch is a terminal
reward and the player respawns elsewhere. The NPC uses only NavBrain's public API:
``act(obs)`` every control step, ``reward(r, terminal=...)`` after it, ``save`` at the end.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def scripted_player(world, rng, state) -> np.ndarray:
    """Flee from the NPC, with a slowly turning random drift so it does not stick to walls."""
    p = np.array(world.player_body.position)
    npc = world.positions()[0]
    away = p - npc
    away /= max(np.hypot(*away), 1e-9)
    state["drift"] += rng.normal(0.0, 0.3)
    drift = np.array([np.cos(state["drift"]), np.sin(state["drift"])])
    centre = np.array([world.width, world.height]) / 2 - p
    v = away + 0.8 * drift + 0.15 * centre / max(np.hypot(*centre), 1.0)
    return v / max(np.hypot(*v), 1e-9) * world.config.player_speed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layout", default="pillars", choices=["open", "pillars", "rooms"])
    ap.add_argument("--headless", action="store_true", help="no window; a scripted player")
    ap.add_argument("--seconds", type=float, default=0.0, help="stop after N simulated s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--png", default=None, help="save the last frame as PNG")
    ap.add_argument("--brain", default=None, help="load/save the NPC's brain (.npz)")
    args = ap.parse_args(argv)
    if args.headless:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    from navbot.brain import NavBrain
    from navbot.render.arena_view import ArenaView
    from navbot.worlds.arena import Arena

    world = Arena(
        {"layout": args.layout, "goal_mode": "follow", "player": True, "player_speed": 2.0,
         "reward_collision": -4.0, "goal_radius": 0.7},
        seed=args.seed,
    )  # fmt: skip
    if args.brain and os.path.exists(args.brain):
        brain = NavBrain.load(args.brain)
    else:
        cfg = {"tau_s": 0.6, "delta_s": 0.3, "sigma_s": 0.3, "gamma": 0.9, "action_bins": 5}
        brain = NavBrain(
            world.observation_space,
            world.action_space,
            {"learner": "case-based", "learner_config": cfg},
            seed=args.seed,
        )
    view = ArenaView(world, render_mode="rgb_array" if args.headless else "human", fps=60)
    rng = np.random.default_rng(args.seed)
    state = {"drift": 0.0}
    keys = {
        pygame.K_LEFT: (-1, 0),
        pygame.K_RIGHT: (1, 0),
        pygame.K_UP: (0, 1),
        pygame.K_DOWN: (0, -1),
    }
    obs = world.observe()[0]
    steps = int(args.seconds / world.control_dt) if args.seconds > 0 else None
    t, catches, last_catch, times = 0, 0, 0.0, []
    while steps is None or t < steps:
        if args.headless:
            world.set_player_velocity(scripted_player(world, rng, state))
        else:
            if view.closed:
                break
            pressed = pygame.key.get_pressed()
            v = np.sum([d for k, d in keys.items() if pressed[k]] or [(0, 0)], axis=0)
            world.set_player_velocity(np.asarray(v, float) * world.config.player_speed)
        action = brain.act(obs, agent_id="npc")
        nxt, r, term, trunc, _ = world.step(action[None, :])
        brain.reward(float(r[0]), terminal=bool(term[0]), agent_id="npc")
        obs = nxt[0]
        if term[0]:
            catches += 1
            times.append(world.time - last_catch)
            last_catch = world.time
        view.status = f"catches {catches}" + (f", last {times[-1]:.1f} s" if times else "")
        view.track()
        if not args.headless:
            view.render()
        t += 1
    if args.png:
        view.save_png(args.png)
    if args.brain:
        brain.save(args.brain)
    half = len(times) // 2
    print(
        f"{world.time:.0f} simulated s: {catches} catches; mean time to catch "
        f"{np.mean(times[:half]) if half else float('nan'):.1f} s (first half) -> "
        f"{np.mean(times[half:]) if times else float('nan'):.1f} s (second half)"
    )
    view.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
