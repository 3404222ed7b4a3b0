"""The planning baseline: A* on the arena's inflated occupancy grid + a steering controller.

For each goal the controller plans once with ``astar`` (and again when the layout changes
or the bot strays), string-pulls the cell path (``smooth_path``) and steers along it:

- seek: head for the farthest path point still in line of sight (pure pursuit);
- arrive: inside ``arrive_radius`` of the final goal the speed falls in proportion to the
  distance (0 disables it: a goal only has to be touched, so braking only loses time);
- avoid: rays cast along the desired heading push the command away from close walls
  (moving obstacles and doors the plan does not know about yet).

It drives the same bodies through the same action interface as a learner
(``world.velocity_to_action``), so their metrics compare directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navbot.planning.astar import astar, line_of_sight, smooth_path

__all__ = ["SteeringConfig", "AStarSteering", "straight_line_actions"]


@dataclass
class SteeringConfig:
    arrive_radius: float = 0.0
    """slow down inside this distance of the final goal (m; 0: never brake)"""
    avoid_range: float = 0.6
    """walls closer than this along the heading rays push the command away (m)"""
    avoid_gain: float = 1.0
    """strength of the push, in units of max speed at zero clearance"""
    replan_dist: float = 1.5
    """replan when the bot is farther than this from its path (m)"""

    def __post_init__(self) -> None:
        for name in ("arrive_radius", "avoid_range", "avoid_gain", "replan_dist"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 <= v < math.inf):
                raise ValueError(f"steering {name} must be a finite number >= 0, got {v!r}")


def straight_line_actions(world) -> np.ndarray:
    """Full speed straight at the goal (or hint): the zero-knowledge reference policy."""
    return np.tile([1.0, 0.0], (len(world.bots), 1))


class AStarSteering:
    """Per-bot plans for one arena; ``actions()`` returns the action batch for its bots."""

    def __init__(self, world, config: SteeringConfig | None = None):
        self.world = world
        self.config = config or SteeringConfig()
        n = len(world.bots)
        self._goal_id = [-2] * n
        self._paths: list[list[np.ndarray]] = [[] for _ in range(n)]
        self._k = [0] * n
        self._changes = len(world.changes)
        self.plans = 0

    def plan(self, i: int) -> list[np.ndarray]:
        w = self.world
        b = w.bots[i]
        pos = np.array(b.body.position)
        start = w._free_cell_near(pos)
        goal = w.grid.cell_of(b.goal)
        cells = None if w.grid.blocked[goal] else astar(w.grid, start, goal)
        self.plans += 1
        if cells is None:
            return [pos, b.goal.copy()]
        pts = [pos] + [w.grid.centre(c) for c in cells[1:-1]] + [b.goal.copy()]
        return smooth_path(w.grid, pts)

    def actions(self) -> np.ndarray:
        w = self.world
        c = self.config
        vmax = w.config.max_speed
        out = np.zeros((len(w.bots), 2))
        changed = len(w.changes) != self._changes
        self._changes = len(w.changes)
        for i, b in enumerate(w.bots):
            if b.idle:
                continue
            pos = np.array(b.body.position)
            if changed or b.goal_id != self._goal_id[i] or w.config.goal_mode == "follow":
                self._paths[i] = self.plan(i)
                self._k[i] = 1
                self._goal_id[i] = b.goal_id
            path, k = self._paths[i], self._k[i]
            path[-1] = b.goal.copy()
            while k < len(path) - 1 and line_of_sight(w.grid, pos, path[k + 1]):
                k += 1
            if np.linalg.norm(path[k] - pos) > c.replan_dist + 2 * w.grid.res and not (
                line_of_sight(w.grid, pos, path[k])
            ):
                self._paths[i] = path = self.plan(i)
                k = 1
            self._k[i] = k
            d = path[k] - pos
            dist = float(np.hypot(*d))
            if dist < 1e-9:
                continue
            speed = vmax
            to_goal = float(np.hypot(*(b.goal - pos)))
            if c.arrive_radius > 0 and k == len(path) - 1 and to_goal < c.arrive_radius:
                speed = vmax * to_goal / c.arrive_radius
            ex = d / dist
            v = ex * speed
            if c.avoid_gain > 0 and c.avoid_range > 0:
                v = v + self._avoid(pos, ex) * vmax
            out[i] = w.velocity_to_action(i, v)
        return out

    def _avoid(self, pos: np.ndarray, ex: np.ndarray) -> np.ndarray:
        w = self.world
        c = self.config
        reading = w.rays(pos, ex)
        clear = reading * w.config.ray_range
        push = np.zeros(2)
        for ang, d in zip(w.ray_angles, clear):
            if d >= c.avoid_range:
                continue
            ca, sa = math.cos(ang), math.sin(ang)
            ray = np.array([ex[0] * ca - ex[1] * sa, ex[0] * sa + ex[1] * ca])
            push -= ray * c.avoid_gain * (1.0 - d / c.avoid_range)
        return push
