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
    total_steps: int | None,
    eval_every: int,
    seed: int,
    schedule=None,
    episode_cap: int = 200,
    eval_grid: int = 50,
    eval_cap: int = 500,
    progress: Progress | None = None,
    *,
    total_episodes: int | None = None,
    eval_episodes=None,
) -> list[dict]:
    """Train ``learner`` on ``world`` for ``total_steps`` learning steps; return the curve.

    Each row of the curve is a dict with the keys of ``CURVE_FIELDS``. ``wall_seconds`` is
    the only field that differs between two runs with the same seed.

    With ``total_episodes`` the run stops after that many learning episodes (``total_steps``
    may then be None, or a cap). ``eval_episodes`` (a collection of episode counts) adds
    greedy evaluations at the end of those episodes, e.g. densely after an engine reversal.
    """
    if total_steps is None and total_episodes is None:
        raise ValueError("give total_steps or total_episodes")
    if total_steps is not None and (not isinstance(total_steps, int) or total_steps < 1):
        raise ValueError(f"total_steps must be an integer >= 1, got {total_steps!r}")
    if total_episodes is not None and (not isinstance(total_episodes, int) or total_episodes < 1):
        raise ValueError(f"total_episodes must be an integer >= 1, got {total_episodes!r}")
    if not isinstance(eval_every, int) or eval_every < 1:
        raise ValueError(f"eval_every must be an integer >= 1, got {eval_every!r}")
    max_steps = total_steps if total_steps is not None else np.iinfo(np.int64).max
    max_episodes = total_episodes if total_episodes is not None else np.iinfo(np.int64).max
    extra = frozenset(int(e) for e in (eval_episodes or ()))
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
    while steps < max_steps and episodes < max_episodes:
        if hasattr(world, "amplitude"):
            world.amplitude = schedule.amplitude(episodes)
        obs, _ = world.reset(seed=world_seed if first else None)
        first = False
        done = False
        while not done and steps < max_steps:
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
        if episodes in extra and curve[-1]["learning_steps"] != steps:
            evaluate(steps, episodes)
    if curve[-1]["learning_steps"] != steps:
        evaluate(steps, episodes)
    return curve
