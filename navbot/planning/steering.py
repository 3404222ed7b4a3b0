"""The planning baseline: A* on the arena's inflated occupancy grid + a steering controller.

For each goal the controller plans once with ``astar`` (and again when the layout changes
or the bot strays), string-pulls the cell path (``smooth_path``) and steers along it:

- seek: head for the farthest path point still in line of sight (pure pursuit);
- arrive: inside ``arrive_radius`` of the final goal the speed falls in proportion to the
  distance (0 disables it: a goal only has to be touched, so braking only loses time);
- avoid: rays cast along the desired heading push the command away from close walls
  (moving obstacles and doors the plan does not know about yet).

It drives the same bodies through the same action interface as a learner
(``world.velocity_to_action``; a car turns the desired velocity into throttle and steer
with ``car_controls``), so their metrics compare directly.

Gains: ``speed`` (the fraction of top speed it asks for) and ``corner_slow`` (how much it
brakes before a path corner) matter on ice; ``heading_gain`` and ``throttle_gain`` steer a
car. The defaults were tuned once on plain ground (``pillars``) and stay fixed, as a
shipped game keeps them; ``navbot.planning.tuning`` re-tunes them per surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navbot.planning.astar import astar, line_of_sight, smooth_path

__all__ = [
    "AStarSteering",
    "SteeringConfig",
    "car_controls",
    "chase_actions",
    "straight_line_actions",
]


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
    speed: float = 1.0
    """fraction of the top speed it asks for"""
    corner_slow: float = 0.0
    """before a path corner of angle a, slow to (1 - corner_slow * a / pi) of that speed"""
    corner_decel: float = 6.0
    """the deceleration (m/s^2) it plans its corner braking with"""
    heading_gain: float = 3.0
    """car: steer = heading_gain * heading error (rad), clipped (3: tuned on pillars)"""
    throttle_gain: float = 1.0
    """car: throttle = throttle_gain * speed error (m/s), clipped"""

    def __post_init__(self) -> None:
        for name in (
            "arrive_radius",
            "avoid_range",
            "avoid_gain",
            "replan_dist",
            "speed",
            "corner_slow",
            "corner_decel",
            "heading_gain",
            "throttle_gain",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 <= v < math.inf):
                raise ValueError(f"steering {name} must be a finite number >= 0, got {v!r}")


def straight_line_actions(world) -> np.ndarray:
    """Full speed straight at the goal (or hint): the zero-knowledge reference policy."""
    if world.config.body == "car":
        return chase_actions(world)
    return np.tile([1.0, 0.0], (len(world.bots), 1))


def chase_actions(world, heading_gain: float = 2.0) -> np.ndarray:
    """Waypoint chasing, no learning: full speed at ``world.target_point`` (the hint
    waypoint with ``route_hint``); a car steers at it with full throttle."""
    out = np.zeros((len(world.bots), 2))
    for i, b in enumerate(world.bots):
        if b.idle:
            continue
        if world.config.body != "car":
            out[i] = (1.0, 0.0)  # the disc's frame already points at the target
            continue
        d = world.target_point(i) - np.array(b.body.position)
        out[i] = car_controls(world, i, d / max(float(np.hypot(*d)), 1e-9) * 1e3, heading_gain)
    return out


def car_controls(world, i: int, v_world, heading_gain: float = 2.0, throttle_gain: float = 1.0):
    """(throttle, steer) that turn car ``i`` toward world velocity ``v_world`` and match
    its speed (capped at twice the top speed); it slows, but keeps rolling, while facing
    away (it cannot turn on the spot) and never reverses."""
    b = world.bots[i]
    v = np.asarray(v_world, dtype=np.float64)
    speed = min(float(np.hypot(*v)), world.config.max_speed * 2)
    ang = b.body.angle
    fx, fy = math.cos(ang), math.sin(ang)
    err = math.atan2(fx * v[1] - fy * v[0], fx * v[0] + fy * v[1])
    steer = max(-1.0, min(1.0, heading_gain * err))
    vx, vy = b.body.velocity
    v_long = vx * fx + vy * fy
    want = speed * max(math.cos(err), 0.35)  # keep rolling: a car turns only when moving
    throttle = max(-1.0, min(1.0, throttle_gain * (want - v_long)))
    if want > 0 and throttle < 0 and v_long < 0.5:
        throttle = 0.0  # never reverse to slow down
    return np.array([throttle, steer])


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
            speed = vmax * c.speed
            to_goal = float(np.hypot(*(b.goal - pos)))
            if c.arrive_radius > 0 and k == len(path) - 1 and to_goal < c.arrive_radius:
                speed = vmax * to_goal / c.arrive_radius
            ex = d / dist
            if c.corner_slow > 0 and k < len(path) - 1:
                nxt = path[k + 1] - path[k]
                turn = math.acos(max(-1.0, min(1.0, float(ex @ nxt) / max(np.hypot(*nxt), 1e-9))))
                v_c = speed * max(1.0 - c.corner_slow * turn / math.pi, 0.0)
                speed = min(speed, math.sqrt(v_c * v_c + 2 * c.corner_decel * dist))
            v = ex * speed
            if c.avoid_gain > 0 and c.avoid_range > 0:
                v = v + self._avoid(pos, ex) * vmax
            if w.config.body == "car":
                out[i] = car_controls(w, i, v, c.heading_gain, c.throttle_gain)
            else:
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
