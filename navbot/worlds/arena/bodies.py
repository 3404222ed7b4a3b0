"""Bot bodies: pymunk discs held to a kinematic control body (pymunk's tank pattern).

A PivotJoint and a GearJoint with ``max_bias = 0`` tie each disc to a kinematic control
body: the joints only cancel the velocity difference, with a bounded force, so the control
body's velocity is a desired-velocity command, the force bound is the acceleration limit
(the ground's grip) and a zero command is ground friction.

On terrain (``drive_discs``, every physics frame) the command is scaled by the surface's
top-speed factor and the engine, the ground's velocity (a conveyor) is added to it, the
force bound is ``max_accel`` times the surface's grip and the engine, and the slope's push
is applied as a force.

A **car** (``drive_cars``) keeps the same joints but drives them like wheels: the control
body moves along the car's heading at the speed the throttle asks for (engine or brake
acceleration added to the current forward speed, capped at the top speed; reverse up to
``car_reverse``; rolling resistance at zero throttle) and at zero sideways speed, so the
grip-bounded pivot both propels the car and stops it sliding sideways (on ice it slides).
Steering sets the control body's turn rate, ``steer * car_turn_rate``, scaled down below
``car_turn_speed``: a car cannot turn on the spot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

__all__ = [
    "BOT_TYPE",
    "CAT_BOT",
    "CAT_PLAYER",
    "CAT_WALL",
    "WALL_TYPE",
    "Bot",
    "control_pair",
    "drive_cars",
    "drive_discs",
    "make_disc",
]

WALL_TYPE, BOT_TYPE = 1, 2
CAT_WALL, CAT_BOT, CAT_PLAYER = 0b001, 0b010, 0b100


@dataclass
class Bot:
    """One bot: its bodies and the bookkeeping of its current goal."""

    body: pymunk.Body
    shape: pymunk.Circle
    control: pymunk.Body
    goal: np.ndarray
    goal_t0: int = 0
    lower_bound: float = math.inf
    timeout: float = math.inf
    goal_id: int = -1
    dist: float = 0.0
    contacts: int = 0
    goal_contacts: int = 0
    idle: bool = False
    prev_pos: np.ndarray = field(default_factory=lambda: np.zeros(2))
    pivot: pymunk.PivotJoint | None = None
    gear: pymunk.GearJoint | None = None


def control_pair(
    space: pymunk.Space, body: pymunk.Body, accel: float
) -> tuple[pymunk.Body, pymunk.PivotJoint, pymunk.GearJoint]:
    """A kinematic control body joined to ``body`` with a force bound of ``mass * accel``."""
    control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    control.position = body.position
    pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
    pivot.max_bias = 0.0  # velocity correction only: friction, not a spring
    pivot.max_force = body.mass * accel
    gear = pymunk.GearJoint(control, body, 0.0, 1.0)
    gear.max_bias = 0.0
    gear.max_force = body.moment * 10.0
    space.add(control, pivot, gear)
    return control, pivot, gear


def make_disc(space: pymunk.Space, pos, radius: float, categories: int, mask: int):
    """A unit-mass frictionless disc at ``pos`` (added to ``space``): (body, shape)."""
    body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, radius))
    body.position = tuple(pos)
    shape = pymunk.Circle(body, radius)
    shape.filter = pymunk.ShapeFilter(categories=categories, mask=mask)
    shape.friction = 0.0
    return body, shape


def drive_discs(world, cmd: np.ndarray) -> None:
    """Set every disc's joint targets and forces for one physics frame on terrain."""
    c, t = world.config, world.terrain
    pos = world.positions()
    grip, speed = t.surface_at(pos)
    cur = t.current_at(pos) if t.spec["currents"] else None
    push = t.slope_accel(pos) if t.has_hills else None
    eng = t.engine
    for i, b in enumerate(world.bots):
        vx, vy = (0.0, 0.0) if b.idle else (cmd[i, 0] * speed[i] * eng, cmd[i, 1] * speed[i] * eng)
        if cur is not None:
            vx, vy = vx + cur[i, 0], vy + cur[i, 1]
        b.control.velocity = (float(vx), float(vy))
        m = b.body.mass
        b.pivot.max_force = m * c.max_accel * grip[i] * eng
        if push is not None:
            b.body.force = (float(m * push[i, 0]), float(m * push[i, 1]))


def drive_cars(world, acts: np.ndarray) -> None:
    """Turn each car's (throttle, steer) into joint targets for one physics frame."""
    c, t = world.config, world.terrain
    dt = world.dt
    pos = world.positions()
    grip, speed = t.surface_at(pos)
    cur = t.current_at(pos) if t.spec["currents"] else None
    push = t.slope_accel(pos) if t.has_hills else None
    eng = t.engine
    for i, b in enumerate(world.bots):
        ang = b.body.angle
        fx, fy = math.cos(ang), math.sin(ang)
        vx, vy = b.body.velocity
        if cur is not None:  # speeds count relative to the moving ground
            vx, vy = vx - cur[i, 0], vy - cur[i, 1]
        vl = vx * fx + vy * fy
        thr, steer = (0.0, 0.0) if b.idle else (float(acts[i, 0]), float(acts[i, 1]))
        if thr > 0:
            a = thr * c.car_engine * eng if vl >= 0 else thr * c.car_brake
        elif thr < 0:
            a = thr * c.car_brake if vl > 0 else thr * c.car_engine * eng
        else:
            a = -math.copysign(min(abs(vl) / dt, c.car_rolling), vl)
        top = c.max_speed * speed[i] * eng
        target = min(max(vl + a * dt, -c.car_reverse), max(top, vl - c.car_rolling * dt))
        ux, uy = fx * target, fy * target
        if cur is not None:
            ux, uy = ux + cur[i, 0], uy + cur[i, 1]
        b.control.velocity = (float(ux), float(uy))
        turn = max(-1.0, min(1.0, vl / c.car_turn_speed))
        b.control.angular_velocity = steer * c.car_turn_rate * turn
        m = b.body.mass
        b.pivot.max_force = m * c.max_accel * grip[i]
        if push is not None:
            b.body.force = (float(m * push[i, 0]), float(m * push[i, 1]))
