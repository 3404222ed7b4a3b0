"""The navbot Gymnasium environments as plain classes (registered in ``navbot.gym``).

Importing this module needs Gymnasium (``pip install navbot[gym]``); ``gymnasium.make``
imports it through the entry points ``navbot.gym.envs:<Class>``.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from navbot.extras import require
from navbot.spaces import Box, Discrete

gym = require("gymnasium", "navbot.gym")
gspaces = require("gymnasium.spaces", "navbot.gym")

__all__ = ["WorldEnv", "MountainCarEnv", "HillCarEnv", "ArenaEnv"]

_NO_LIMIT = sys.maxsize  # the unwrapped world never truncates; TimeLimit does


def box(b: Box):
    return gspaces.Box(b.low.astype(np.float32), b.high.astype(np.float32), dtype=np.float32)


def check_mode(cls, render_mode):
    if render_mode is not None and render_mode not in cls.metadata["render_modes"]:
        raise ValueError(
            f"render_mode {render_mode!r} is not supported by {cls.__name__}; expected one "
            f"of {cls.metadata['render_modes']} or None"
        )


# -- rendering without pygame: a small numpy rasterizer for the analytic Mountain-Car ----------
def _mountain_car_frame(x: float, push: float, width: int = 600, height: int = 400) -> np.ndarray:
    """An RGB frame of the analytic Mountain-Car: the track ``sin(3x)``, the flag, the car."""
    x_min, x_max = -1.2, 0.6
    scale = width / (x_max - x_min)

    def y_px(xs):
        return (height - 40 - (np.sin(3.0 * xs) * 0.45 + 0.55) * scale * 0.9).astype(np.int64)

    img = np.full((height, width, 3), 255, dtype=np.uint8)
    cols = np.arange(width)
    ground = y_px(x_min + cols / scale)
    rows = np.arange(height)[:, None]
    img[rows >= ground[None, :]] = (120, 170, 90)
    img[np.abs(rows - ground[None, :]) <= 1] = (40, 60, 30)
    # flag at the goal x = 0.5
    fx = int((0.5 - x_min) * scale)
    fy = int(y_px(np.array([0.5]))[0])
    img[fy - 40 : fy, fx : fx + 2] = (0, 0, 0)
    for k in range(12):
        img[fy - 40 + k // 2 : fy - 28 - k // 2, fx + 2 + k] = (220, 200, 0)
    # the car: a disc on the track, and the engine push as a short bar
    cx = int((float(np.clip(x, x_min, x_max)) - x_min) * scale)
    cy = int(y_px(np.array([x]))[0]) - 10
    yy, xx = np.ogrid[:height, :width]
    img[(yy - cy) ** 2 + (xx - cx) ** 2 <= 100] = (200, 30, 30)
    if push:
        lo, hi = sorted((cx, cx + int(25 * push)))
        img[max(cy - 1, 0) : cy + 2, max(lo, 0) : max(hi, 0)] = (30, 30, 200)
    return img


class WorldEnv(gym.Env):
    """A single-agent navbot world (the MountainCar interface) behind Gymnasium's API.

    ``world`` is a name of ``navbot.worlds.WORLDS``; ``world_kwargs`` go to the world's
    constructor. ``env.unwrapped.world`` is the live world (set ``world.amplitude`` for
    reversal/drift experiments). Rendering: the numpy Mountain-Car frame (``HillCarEnv``
    attaches the hill's pygame view to its world instead).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, world="mountain-car", render_mode: str | None = None, **world_kwargs):
        from navbot.worlds import make_world

        check_mode(type(self), render_mode)
        self.world = make_world(world, **world_kwargs)
        self.world_name = world
        self.world.max_episode_steps = _NO_LIMIT  # car worlds; TimeLimit truncates
        if not isinstance(self.world.observation_space, Box):
            raise ValueError(f"world {world!r} needs a Box observation space")
        self.observation_space = box(self.world.observation_space)
        act = self.world.action_space
        self.action_space = gspaces.Discrete(act.n) if isinstance(act, Discrete) else box(act)
        self.render_mode = render_mode
        self._last_push = 0.0

    def _obs(self, state) -> np.ndarray:
        obs = np.asarray(state, dtype=np.float32)
        # float32 rounding of the world's float64 bounds can differ by an ulp
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.world.np_random = self.np_random  # one generator: Gymnasium's
        obs, info = self.world.reset(options=options)
        self._last_push = 0.0
        return self._obs(obs), dict(info)

    def step(self, action):
        if isinstance(self.action_space, gspaces.Discrete):
            action = int(action)
            values = getattr(self.world.action_space, "values", ())
            self._last_push = float(values[action]) if values else 0.0
        else:
            action = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
            self._last_push = float(action.reshape(-1)[0])
        obs, reward, terminated, truncated, info = self.world.step(action)
        return self._obs(obs), float(reward), bool(terminated), bool(truncated), dict(info)

    def render(self):
        if self.render_mode is None:
            return None
        state = np.asarray(self.world.state, dtype=np.float64)
        return _mountain_car_frame(float(state[0]), self._last_push)

    def close(self):
        if hasattr(self.world, "close"):
            self.world.close()


class MountainCarEnv(WorldEnv):
    """The analytic Mountain-Car (discrete or continuous engine); numpy rgb_array frames."""


class HillCarEnv(WorldEnv):
    """The pymunk hill world; frames from its pygame view (``navbot.render``)."""

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, world="hill", render_mode: str | None = None, **world_kwargs):
        super().__init__(world, render_mode, **world_kwargs)
        if render_mode is not None:  # the env attaches the view: a world never builds one
            from navbot.render.hill_view import HillView

            fps = self.metadata["render_fps"]
            self.world.attach_view(HillView(render_mode=render_mode, fps=fps))

    def render(self):
        if self.render_mode is None:
            return None
        frame = self.world.render()
        return None if self.render_mode == "human" else frame


class ArenaEnv(gym.Env):
    """One bot of the navigation arena; a Gymnasium episode is one goal.

    ``terminated``: the bot reached its goal; ``truncated``: the goal timed out (the
    arena's own timeout, ``timeout_factor`` x its lower bound) or the TimeLimit
    wrapper's step limit. ``reset`` rebuilds the arena with a seed drawn from
    ``np_random``. Keyword options go to ``ArenaConfig`` (``layout="rooms"``...).
    NavBrain itself needs no episodes: a game can drive ``navbot.worlds.arena`` directly.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 15}

    def __init__(self, render_mode: str | None = None, **config):
        from navbot.worlds import make_world

        check_mode(type(self), render_mode)
        if config.get("n_bots", 1) != 1:
            raise ValueError(f"ArenaEnv drives one bot, got n_bots={config['n_bots']!r}")
        self.world = make_world("arena", **config)
        self.observation_space = box(self.world.observation_space)
        self.action_space = box(self.world.action_space)
        self.render_mode = render_mode
        self._view = None  # the arena's pygame view (navbot.render), made on first render

    def _draw(self):
        if self._view is None:
            from navbot.render.arena_view import ArenaView

            self._view = ArenaView(
                self.world, render_mode=self.render_mode, fps=self.metadata["render_fps"]
            )
        frame = self._view.render()
        return None if self.render_mode == "human" else frame

    def render(self):
        return None if self.render_mode is None else self._draw()

    def close(self):
        if self._view is not None:
            self._view.close()
            self._view = None

    def _obs(self, obs) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32).reshape(self.observation_space.shape)
        return np.clip(o, self.observation_space.low, self.observation_space.high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; expected none")
        obs = self.world.reset(seed=int(self.np_random.integers(2**31)))
        if self._view is not None:
            for trail in self._view.trails:
                trail.clear()
        if self.render_mode == "human":
            self._draw()
        return self._obs(obs[0]), {"time": float(self.world.time)}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(1, 2)
        obs, rewards, term, trunc, info = self.world.step(a)
        out = {"time": float(self.world.time), "events": list(info["events"])}
        if self._view is not None:
            self._view.track()
        if self.render_mode == "human":
            self._draw()
        if trunc[0]:
            # the observation of the old goal; obs already shows the next goal
            return self._obs(info["final_obs"][0]), float(rewards[0]), False, True, out
        return self._obs(obs[0]), float(rewards[0]), bool(term[0]), False, out
