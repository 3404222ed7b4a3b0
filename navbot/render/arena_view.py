"""Pygame view of the arena, through the shared ``navbot.render.view.View``.

Draws the terrain (ice blue, mud brown, hills and pits shaded by height, conveyor belts with
arrows), walls, pillars, doors (closed: filled; open: outlined), goals with a line from each
bot, bots with their velocity (cars also with their heading), the ray sensors to their hit
points, trails, the route waypoint each bot steers for (green, with a line) and the player.
``render()`` returns an ``(h, w, 3)`` uint8 array in ``"rgb_array"`` mode (headless) and
shows a window in ``"human"`` mode; ``save_png`` and the View's ``frames_dir`` /
``keep_frames`` + ``save_gif`` record frames.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pygame

from navbot.render.view import View, draw_text, to_screen

__all__ = ["ArenaView"]

WALL = (60, 60, 70)
DOOR_OPEN = (150, 150, 160)
GOAL = (235, 160, 40)
RAY = (120, 170, 220)
TRAIL = (170, 170, 175)
PLAYER = (214, 69, 65)
HINT = (40, 160, 70)
SURFACE = {"ice": (214, 236, 255), "mud": (226, 208, 185)}
BELT = (222, 240, 214)
BOT_COLORS = (
    (52, 120, 205),
    (140, 90, 180),
    (70, 150, 90),
    (30, 140, 160),
    (190, 110, 40),
    (100, 100, 200),
)


class ArenaView:
    """A view of one ``Arena``; ``scale`` pixels per metre, a HUD line on top."""

    def __init__(
        self,
        world,
        render_mode: str = "rgb_array",
        scale: int = 50,
        trail: int = 90,
        show_rays: bool = True,
        max_bots_drawn: int = 100,
        **view_kwargs,
    ):
        if not isinstance(scale, int) or scale < 4:
            raise ValueError(f"arena view scale must be an integer >= 4 px/m, got {scale!r}")
        if not isinstance(trail, int) or trail < 0:
            raise ValueError(f"arena view trail must be an integer >= 0, got {trail!r}")
        self.world = world
        self.hud = 24
        size = (int(world.width * scale), int(world.height * scale) + self.hud)
        self.view = View(size, render_mode=render_mode, title="navbot arena", **view_kwargs)
        self.scale = scale
        self.show_rays = show_rays
        self.max_bots_drawn = max_bots_drawn
        self.trails = [deque(maxlen=trail) for _ in world.bots]
        self.status = ""
        self._terrain_key = None
        self._terrain_img = None

    @property
    def closed(self) -> bool:
        return self.view.closed

    def _area(self) -> pygame.Rect:
        w, h = self.view.size
        return pygame.Rect(0, self.hud, w, h - self.hud)

    def _pts(self, p) -> np.ndarray:
        return to_screen(p, (0, 0, self.world.width, self.world.height), self._area())

    def to_world(self, pixel) -> np.ndarray:
        """World point (m) under a screen pixel (for mouse clicks)."""
        a = self._area()
        x = (pixel[0] - a.left) / a.width * self.world.width
        y = (a.bottom - pixel[1]) / a.height * self.world.height
        return np.array([x, y], dtype=np.float64)

    def _rect(self, rect) -> pygame.Rect:
        x0, y0, x1, y1 = rect
        (a, b), (c, d) = self._pts([[x0, y1], [x1, y0]])
        return pygame.Rect(int(a), int(b), max(int(c - a), 1), max(int(d - b), 1))

    def track(self, pos: np.ndarray | None = None) -> None:
        """Extend the trails without drawing (call every step in headless runs)."""
        pos = self.world.positions() if pos is None else pos
        for i in range(min(len(self.trails), len(pos))):
            if not self.trails[i] or np.any(self.trails[i][-1] != pos[i]):
                self.trails[i].append(pos[i].copy())

    def _terrain(self) -> pygame.Surface | None:
        """The terrain layer (cached until the terrain table changes)."""
        import json

        t = self.world.layout.get("terrain")
        key = json.dumps(t, sort_keys=True) if t else None
        if key == self._terrain_key:
            return self._terrain_img
        self._terrain_key, self._terrain_img = key, None
        if t is None:
            return None
        area = self._area()
        img = pygame.Surface(area.size)
        img.fill((255, 255, 255))
        img.fill(SURFACE.get(t["surface"], (255, 255, 255)))
        for p in t["patches"]:
            r = self._rect(p["rect"]).move(0, -area.top)
            img.fill(SURFACE.get(p["surface"], (255, 255, 255)), r)
        for c in t["currents"]:
            img.fill(BELT, self._rect(c["rect"]).move(0, -area.top))
        if t["hills"]:
            step = 4
            xs = (np.arange(0, area.width, step) + step / 2) / area.width * self.world.width
            ys = (area.height - np.arange(0, area.height, step) - step / 2) / area.height
            X, Y = np.meshgrid(xs, ys * self.world.height)
            h = self.world.terrain.height(np.stack([X.ravel(), Y.ravel()], axis=1))
            h = h.reshape(X.shape)
            top = max(float(np.abs(h).max()), 1e-9)
            for (r, c), v in np.ndenumerate(h):
                if abs(v) > 0.02 * top:
                    k = int(90 * abs(v) / top)
                    col = (
                        (255 - k, 255 - k // 2, 255 - k) if v > 0 else (255 - k // 2, 255 - k, 255)
                    )
                    img.fill(col, pygame.Rect(c * step, r * step, step, step))
        self._terrain_img = img
        return img

    def _draw_currents(self, surf) -> None:
        for c in self.world.layout["terrain"]["currents"]:
            x0, y0, x1, y1 = c["rect"]
            v = np.asarray(c["velocity"], dtype=float)
            for y in np.linspace(y0 + 1, y1 - 1, 5):
                a, b = self._pts([[(x0 + x1) / 2, y], [(x0 + x1) / 2 + 0.4 * v[0], y + 0.4 * v[1]]])
                pygame.draw.line(surf, (110, 160, 90), a, b, 2)
                pygame.draw.circle(surf, (110, 160, 90), b, 3)

    def _draw_walls(self, surf) -> None:
        w, s = self.world, self.scale
        pygame.draw.rect(surf, WALL, self._area(), 3)
        for item in w.layout["boxes"]:
            if not item.get("hidden"):
                pygame.draw.rect(surf, WALL, self._rect(item["rect"]))
        for item in w.layout["doors"]:
            if item["open"]:
                pygame.draw.rect(surf, DOOR_OPEN, self._rect(item["rect"]), 1)
            else:
                pygame.draw.rect(surf, WALL, self._rect(item["rect"]))
        for item in w.layout["circles"]:
            (cx, cy) = self._pts(item["center"])[0]
            if item.get("hidden"):
                pygame.draw.circle(surf, DOOR_OPEN, (cx, cy), item["radius"] * s, 1)
            else:
                pygame.draw.circle(surf, WALL, (cx, cy), item["radius"] * s)

    def _draw_goal(self, surf, i: int, p) -> None:
        """Bot i's line to its goal, the goal, and the route waypoint when there is one."""
        w = self.world
        g = self._pts(w.bots[i].goal)[0]
        pygame.draw.line(surf, (225, 215, 190), p, g, 1)
        pygame.draw.circle(surf, GOAL, g, w.config.goal_radius * self.scale, 2)
        if w.config.route_hint:
            wp = self._pts(w.hint_point(i))[0]
            pygame.draw.line(surf, HINT, p, wp, 2)
            pygame.draw.circle(surf, HINT, wp, 5)

    def _draw_rays(self, surf, i: int, p, pos, obs_row) -> None:
        w = self.world
        ex, _ = w.frame_basis(i)
        reach = obs_row[3:] * w.config.ray_range + w.config.bot_radius
        for ang, r in zip(w.ray_angles, reach):
            ca, sa = np.cos(ang), np.sin(ang)
            d = np.array([ex[0] * ca - ex[1] * sa, ex[0] * sa + ex[1] * ca])
            pygame.draw.line(surf, RAY, p, self._pts(pos + r * d)[0], 1)

    def _draw_bots(self, surf) -> None:
        w, s = self.world, self.scale
        pos = w.positions()
        vel = w.velocities()
        n = min(len(w.bots), self.max_bots_drawn)
        self.track(pos)
        obs = w.observe(list(range(n))) if self.show_rays else None
        for i in range(n):
            b = w.bots[i]
            color = BOT_COLORS[i % len(BOT_COLORS)]
            if len(self.trails[i]) > 1:
                pygame.draw.lines(surf, TRAIL, False, self._pts(np.array(self.trails[i])), 1)
            p = self._pts(pos[i])[0]
            if not b.idle:
                self._draw_goal(surf, i, p)
            if obs is not None and not b.idle:
                self._draw_rays(surf, i, p, pos[i], obs[i])
            pygame.draw.circle(surf, color, p, w.config.bot_radius * s)
            tip = self._pts(pos[i] + vel[i] * 0.25)[0]
            pygame.draw.line(surf, (250, 250, 250), p, tip, 2)
            if w.config.body == "car":
                ang = b.body.angle
                nose = pos[i] + 1.3 * w.config.bot_radius * np.array([np.cos(ang), np.sin(ang)])
                pygame.draw.line(surf, (20, 20, 20), p, self._pts(nose)[0], 3)

    def draw(self) -> pygame.Surface:
        w = self.world
        surf = self.view.begin()
        ter = self._terrain()
        if ter is not None:
            surf.blit(ter, self._area().topleft)
            self._draw_currents(surf)
        self._draw_walls(surf)
        self._draw_bots(surf)
        if w.player_body is not None:
            pp = self._pts(np.array(w.player_body.position))[0]
            pygame.draw.circle(surf, PLAYER, pp, w.config.bot_radius * self.scale)
        done = [r for r in w.records]
        reached = sum(r["reached"] for r in done)
        eng = "" if w.terrain.engine == 1.0 else f"   engine {w.terrain.engine:.0%}"
        text = f"t = {w.time:6.1f} s   goals reached {reached} / {len(done)}{eng}   {self.status}"
        draw_text(surf, text, (6, 5), size=20)
        return surf

    def render(self) -> np.ndarray | None:
        """Draw and present one frame (an rgb array headless, None in a window)."""
        self.draw()
        return self.view.present()

    def save_png(self, path) -> None:
        self.draw()
        self.view.save_png(path)

    def close(self) -> None:
        self.view.close()
