"""Bit-identity check for pure speed-ups of the tick (issue 11, session 4).

Runs NavBrain act + reward for a few thousand ticks on Mountain-Car (2-D) and on
Gymnasium CartPole-v1 (4-D: large active sets, learned weights, the budget guard) for the
planning, model-free and paper presets, then a greedy batch over fixed states, and prints
one SHA-256 per run over the actions, the greedy batch and the case base (centres, values).
Run it before and after a change: equal hashes mean equal curves, bit for bit.

    python3 docs/notes/issue-11-hash.py [--ticks 3000]
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np


def _digest(h, *arrays) -> None:
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())


def mountain_car(preset: str, ticks: int) -> str:
    from navbot.brain import NavBrain
    from navbot.worlds import MountainCar

    world = MountainCar()
    cfg = {"learner": "case-based", "learner_config": {"preset": preset}}
    brain = NavBrain(MountainCar.observation_space, {"n": 3}, cfg, seed=0)
    obs = world.reset(seed=0)[0]
    acts = np.empty(ticks, dtype=np.int64)
    for t in range(ticks):
        a = brain.act(obs)
        acts[t] = a
        nxt, r, term, trunc, _ = world.step(a)
        brain.reward(r, terminal=term, truncated=trunc, final_obs=nxt if trunc else None)
        obs = world.reset()[0] if term or trunc else nxt
    box = MountainCar.observation_space
    X = np.random.default_rng(1).uniform(box.low, box.high, size=(500, box.dim))
    return _hash(brain, acts, X)


def cartpole(preset: str, ticks: int) -> str:
    import gymnasium as gym

    from navbot.gym_brain import GymBrain

    env = gym.make("CartPole-v1")
    g = GymBrain.for_env(env, {"learner": "case-based", "learner_config": {"preset": preset}},
                         seed=0, obs_bounds="auto")  # fmt: skip
    obs, _ = env.reset(seed=0)
    acts = np.empty(ticks, dtype=np.int64)
    for t in range(ticks):
        a = g.act(obs)
        acts[t] = a
        obs2, r, term, trunc, _ = env.step(a)
        g.reward(r, terminal=term, truncated=trunc, next_obs=obs2)
        obs = env.reset()[0] if term or trunc else obs2
    box = g.observation_box
    X = np.random.default_rng(1).uniform(box.low, box.high, size=(500, box.dim))
    return _hash(g.brain, acts, X)


def _hash(brain, acts, X) -> str:
    h = hashlib.sha256()
    cb = brain.learner.cases
    n = cb.n
    _digest(h, acts, brain.learner.greedy_actions(X), cb.S[:n], cb.Q[:n], cb.state_weights)
    return h.hexdigest()[:16]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ticks", type=int, default=3000)
    args = p.parse_args()
    for preset in ("planning", "model-free", "paper"):
        print(f"mountain-car {preset:<11}{mountain_car(preset, args.ticks)}", flush=True)
        print(f"cartpole     {preset:<11}{cartpole(preset, args.ticks)}", flush=True)


if __name__ == "__main__":
    main()
