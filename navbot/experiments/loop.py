"""The training loop of the paper's protocol, for one learner, one world and one seed.

Learning episodes start at random states and last at most ``episode_cap`` steps. Every
``eval_every`` learning steps (and at step 0) the greedy policy is measured with the
evaluation protocol. A schedule, consulted at the start of each learning episode, sets the
engine amplitude; evaluation runs at the amplitude in force at that moment.
"""

from __future__ import annotations

import time

import numpy as np

from navbot.evaluation import evaluate_policy
from navbot.progress import Progress
from navbot.schedules import Constant

__all__ = ["CURVE_FIELDS", "train_run", "seeds_for"]

CURVE_FIELDS = (
    "learning_steps",
    "episodes",
    "amplitude",
    "mean_steps",
    "median_steps",
    "max_steps",
    "success",
    "items",
    "wall_seconds",
)


def seeds_for(seed: int) -> tuple[int, int]:
    """Independent world and learner seeds derived from one run seed."""
    a, b = np.random.SeedSequence(int(seed)).generate_state(2)
    return int(a), int(b)


def train_run(
    world,
    learner,
    total_steps: int,
    eval_every: int,
    seed: int,
    schedule=None,
    episode_cap: int = 200,
    eval_grid: int = 50,
    eval_cap: int = 500,
    progress: Progress | None = None,
) -> list[dict]:
    """Train ``learner`` on ``world`` for ``total_steps`` learning steps; return the curve.

    Each row of the curve is a dict with the keys of ``CURVE_FIELDS``. ``wall_seconds`` is
    the only field that differs between two runs with the same seed.
    """
    if not isinstance(total_steps, int) or total_steps < 1:
        raise ValueError(f"total_steps must be an integer >= 1, got {total_steps!r}")
    if not isinstance(eval_every, int) or eval_every < 1:
        raise ValueError(f"eval_every must be an integer >= 1, got {eval_every!r}")
    schedule = schedule or Constant(getattr(world, "amplitude", 1.0))
    world.max_episode_steps = episode_cap
    world_seed, _ = seeds_for(seed)
    t0 = time.perf_counter()
    curve: list[dict] = []

    def evaluate(steps: int, episodes: int) -> None:
        res = evaluate_policy(world, learner.greedy_actions, n_grid=eval_grid, cap=eval_cap)
        curve.append(
            {
                "learning_steps": steps,
                "episodes": episodes,
                "amplitude": float(getattr(world, "amplitude", 1.0)),
                "mean_steps": res.mean,
                "median_steps": res.median,
                "max_steps": res.max,
                "success": res.success,
                "items": int(learner.stats().get("items", 0)),
                "wall_seconds": round(time.perf_counter() - t0, 3),
            }
        )
        if progress is not None:
            progress.update(steps, mean=f"{res.mean:.1f}", episodes=episodes)

    steps = episodes = 0
    first = True
    evaluate(0, 0)
    while steps < total_steps:
        if hasattr(world, "amplitude"):
            world.amplitude = schedule.amplitude(episodes)
        obs, _ = world.reset(seed=world_seed if first else None)
        first = False
        done = False
        while not done and steps < total_steps:
            action = learner.act(obs, explore=True)
            nxt, reward, terminated, truncated, _ = world.step(action)
            learner.learn(obs, action, reward, nxt, terminated)
            obs = nxt
            steps += 1
            done = terminated or truncated
            if steps % eval_every == 0:
                evaluate(steps, episodes + int(done))
        learner.end_episode()
        episodes += 1
    if curve[-1]["learning_steps"] != steps:
        evaluate(steps, episodes)
    return curve
