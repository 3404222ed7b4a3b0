"""Drawing the hill world: the hill, the wall, the goal flag, the wheel, the engine force,
and an inset of a greedy policy over (position, velocity).

>>> view = HillView(render_mode="rgb_array")
>>> frame = view.draw(world, policy=learner.greedy_actions, lines=["episode 3"])

The scene uses one scale for both axes (metres, y up). The policy inset colours each cell
of a 40 x 40 grid over the observation box by the policy's action there (red = push left,
grey = coast, blue = push right; continuous pushes blend between them), with the car's
current state as a dot.
"""

from __future__ import annotations

import numpy as np
import pygame

from navbot.render.view import (
    ACTION_PALETTE,
    INK,
    View,
    draw_policy_map,
    draw_text,
    to_screen,
)

__all__ = ["HillView"]

SKY = (232, 241, 250)
GROUND = (120, 156, 96)
GROUND_EDGE = (70, 100, 60)
WHEEL = (40, 40, 48)
FORCE = (230, 120, 20)


class HillView:
    """A pygame view of a :class:`navbot.worlds.hill.HillWorld` (see module docstring)."""

    def __init__(
        self,
        render_mode: str = "rgb_array",
        size: tuple[int, int] = (800, 400),
        fps: int = 10,
        frames_dir=None,
        record_every: int = 1,
        keep_frames: bool = False,
        inset_cells: int = 40,
    ):
        from navbot.worlds import hill

        self.hill = hill
        self.view = View(
            size,
            render_mode,
            title="navbot: hill",
            fps=fps,
            frames_dir=frames_dir,
            record_every=record_every,
            keep_frames=keep_frames,
        )
        self.inset_cells = inset_cells
        w, h = size
        # One scale on both axes: fit the track's width, put the valley near the bottom.
        self.scale = w / (hill.TRACK_RIGHT - hill.TRACK_LEFT)
        y0 = -hill.HILL_HEIGHT - 0.6
        self.world_rect = (hill.TRACK_LEFT, y0, hill.TRACK_RIGHT, y0 + h / self.scale)
        self.scene = pygame.Rect(0, 0, w, h)
        xs = np.linspace(hill.TRACK_LEFT, hill.TRACK_RIGHT, 400)
        top = np.stack([xs, hill.hill_height(xs)], axis=1)
        poly = np.vstack([top, [[hill.TRACK_RIGHT, y0 - 1.0], [hill.TRACK_LEFT, y0 - 1.0]]])
        self._ground = [tuple(p) for p in self._px(poly)]
        self._ridge = [tuple(p) for p in self._px(top)]
        self.inset = pygame.Rect(16, 28, min(220, w // 3), min(150, h // 3))

    @property
    def render_mode(self) -> str:
        return self.view.render_mode

    @property
    def frames(self) -> list[np.ndarray]:
        return self.view.frames

    @property
    def closed(self) -> bool:
        return self.view.closed

    def _px(self, pts) -> np.ndarray:
        return to_screen(np.asarray(pts, dtype=np.float64), self.world_rect, self.scene)

    def draw(self, world, policy=None, lines: list[str] | None = None) -> np.ndarray | None:
        """Draw ``world``'s current state; returns the frame in ``rgb_array`` mode.

        ``policy`` (default ``world.policy``) is any batch policy ``states -> actions``;
        ``lines`` (default ``world.info_lines``) are shown at the top right.
        """
        hill = self.hill
        s = self.view.begin(SKY)
        pygame.draw.polygon(s, GROUND, self._ground)
        pygame.draw.lines(s, GROUND_EDGE, False, self._ridge, 2)
        # The wall at the left edge.
        wall = self._px([[hill.WALL_X, hill.hill_height(hill.WALL_X) - 1.0], [hill.WALL_X, 2.5]])
        pygame.draw.line(s, (90, 90, 90), tuple(wall[0]), tuple(wall[1]), 5)
        # The goal flag on the right summit.
        g = hill.GOAL_X
        base, top = self._px([[g, hill.hill_height(g)], [g, hill.hill_height(g) + 2.0]])
        pygame.draw.line(s, INK, tuple(base), tuple(top), 2)
        flag = [tuple(top), (top[0] + 22, top[1] + 7), (top[0], top[1] + 14)]
        pygame.draw.polygon(s, (220, 40, 40), flag)
        # The wheel, with a spoke so that rolling shows.
        x, v = (float(c) for c in world.state)
        centre = np.array([x, float(hill.PATH.height(np.array([x]))[0])])
        c_px = self._px(centre[None])[0]
        r_px = max(3, int(round(hill.CAR_RADIUS * self.scale)))
        pygame.draw.circle(s, WHEEL, (int(c_px[0]), int(c_px[1])), r_px)
        a = float(getattr(world, "wheel_angle", 0.0))
        spoke = centre + hill.CAR_RADIUS * np.array([np.cos(a), np.sin(a)])
        pygame.draw.line(s, (230, 230, 230), tuple(c_px), tuple(self._px(spoke[None])[0]), 2)
        # The engine force: along the heading, length proportional to push * amplitude.
        push = float(getattr(world, "last_push", 0.0)) * float(getattr(world, "amplitude", 1.0))
        if push != 0.0:
            tx, ty = hill.PATH.tangent(np.array([x]))
            tip = centre + 1.8 * push * np.array([tx[0], ty[0]])
            t_px = self._px(tip[None])[0]
            pygame.draw.line(s, FORCE, tuple(c_px), tuple(t_px), 4)
            pygame.draw.circle(s, FORCE, (int(t_px[0]), int(t_px[1])), 4)
        # The inset: the greedy policy over (x, v).
        policy = policy if policy is not None else getattr(world, "policy", None)
        if policy is not None:
            box = world.observation_space
            draw_policy_map(
                s,
                self.inset,
                policy,
                box.low,
                box.high,
                n=self.inset_cells,
                marker=world.state,
                title="greedy policy: x across, v up",
            )
            self._draw_key(s)
        # Figures at the top right.
        lines = list(lines if lines is not None else getattr(world, "info_lines", []))
        lines.append(f"x {x:+6.2f} m   v {v:+5.2f} m/s   A {world.amplitude:+.2f}")
        right = self.scene.width - 330
        for k, text in enumerate(lines):
            draw_text(s, text, (right, 10 + 18 * k), 18)
        return self.view.present()

    def _draw_key(self, s) -> None:
        """The inset's colour key, under it: what each colour does."""
        x, y = self.inset.left, self.inset.bottom + 5
        for colour, name in zip(ACTION_PALETTE, ("push left", "coast", "push right")):
            pygame.draw.rect(s, colour, pygame.Rect(x, y + 2, 12, 12))
            pygame.draw.rect(s, INK, pygame.Rect(x, y + 2, 12, 12), 1)
            draw_text(s, name, (x + 16, y), 15)
            x += 20 + 7 * len(name)

    def save_png(self, path):
        return self.view.save_png(path)

    def close(self) -> None:
        self.view.close()
