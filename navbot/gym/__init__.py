"""navbot worlds as Gymnasium environments (optional extra: ``pip install navbot[gym]``).

Importing this module registers the navbot ids with Gymnasium (when it is installed)::

    import gymnasium
    import navbot.gym  # noqa: F401  (registers "navbot/...")
    env = gymnasium.make("navbot/MountainCar-v0")
    # or, without the import: gymnasium.make("navbot.gym:navbot/MountainCar-v0")

Registered ids (``ENV_IDS``; an id is registered when its world exists in
``navbot.worlds``): ``navbot/MountainCar-v0`` and ``navbot/MountainCarContinuous-v0``
(the analytic car, navbot's protocol: uniform random starts, -1 a step, 200 steps),
``navbot/HillCar-v0`` and ``navbot/HillCarContinuous-v0`` (the pymunk hill),
``navbot/Arena-v0`` (one arena bot; an episode is one goal; its pygame view).

Conventions bent to Gymnasium's:
- observations are float32 (the worlds compute in float64; float32 rounding is monotone,
  so a world state inside its box stays inside the float32 box);
- the env's random generator is Gymnasium's ``np_random`` (seeded by ``reset(seed=)``) and
  the world draws its starts from that same generator;
- the time limit belongs to the ``TimeLimit`` wrapper of ``gymnasium.make``
  (``max_episode_steps``); the unwrapped env never truncates by itself;
- ``reset(options={"state": ...})`` places the world at a given state, as the worlds do.

Gymnasium itself is imported lazily: this package imports without it. The env classes are
plain classes in ``navbot.gym.envs``, registered by string entry points
(``navbot.gym.envs:MountainCarEnv``...), so Gymnasium imports them only when one is made.
"""

from __future__ import annotations

__all__ = ["ENV_IDS", "WorldEnv", "register_envs", "registered_ids"]  # noqa: F822 (lazy)

#: Gymnasium id -> (navbot world name, entry class, make kwargs, max_episode_steps,
#: reward_threshold). Mountain-Car thresholds: mean return -55 over uniform starts, i.e.
#: better than the paper's tabular level (56 steps); the optimum is about -49.3.
ENV_IDS: dict[str, tuple[str, str, dict, int, float | None]] = {
    "navbot/MountainCar-v0": ("mountain-car", "MountainCarEnv", {}, 200, -55.0),
    "navbot/MountainCarContinuous-v0": (
        "mountain-car-continuous", "MountainCarEnv", {}, 200, -55.0,
    ),
    "navbot/HillCar-v0": ("hill", "HillCarEnv", {}, 200, None),
    "navbot/HillCarContinuous-v0": ("hill-continuous", "HillCarEnv", {}, 200, None),
    "navbot/Arena-v0": ("arena", "ArenaEnv", {}, 1000, None),
}  # fmt: skip


def _gymnasium():
    try:
        import gymnasium
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "navbot.gym needs Gymnasium: install the extra with `pip install navbot[gym]`"
        ) from exc
    return gymnasium


def _available_worlds() -> dict:
    from navbot.worlds import WORLDS

    return WORLDS


def registered_ids() -> list[str]:
    """The ids of ``ENV_IDS`` whose world exists in this checkout (and so are registered)."""
    worlds = _available_worlds()
    return [eid for eid, (name, *_rest) in ENV_IDS.items() if name in worlds]


def register_envs() -> list[str]:
    """Register every available navbot world with Gymnasium (idempotent); return the ids."""
    gym = _gymnasium()
    ids = registered_ids()
    for eid in ids:
        world, cls, kwargs, max_steps, threshold = ENV_IDS[eid]
        if eid in gym.registry:
            continue
        gym.register(
            id=eid,
            entry_point=f"navbot.gym.envs:{cls}",
            kwargs=kwargs if cls == "ArenaEnv" else {"world": world, **kwargs},
            max_episode_steps=max_steps,
            reward_threshold=threshold,
        )
    return ids


_CLASS_NAMES = ("WorldEnv", "MountainCarEnv", "HillCarEnv", "ArenaEnv")


def __getattr__(name: str):
    if name in _CLASS_NAMES:
        _gymnasium()  # the clear message when Gymnasium is missing
        from navbot.gym import envs

        return getattr(envs, name)
    raise AttributeError(f"module 'navbot.gym' has no attribute {name!r}")


try:  # register on import when Gymnasium is there; stay importable when it is not
    import gymnasium as _gym  # noqa: F401
except ImportError:  # pragma: no cover
    pass
else:
    register_envs()
