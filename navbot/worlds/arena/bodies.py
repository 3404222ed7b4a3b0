"""Bot bodies: pymunk discs held to a kinematic control body (pymunk's tank pattern).

A PivotJoint and a GearJoint with ``max_bias = 0`` tie each disc to a kinematic control
body: the joints only cancel the velocity difference, with a bounded force, so the control
body's velocity is a desired-velocity command, the force bound is the acceleration limit
(the ground's grip) and a zero command is ground friction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

__all__ = ["BOT_TYPE", "CAT_BOT", "CAT_PLAYER", "CAT_WALL", "WALL_TYPE", "Bot"]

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


def control_pair(
    space: pymunk.Space, body: pymunk.Body, accel: float
) -> tuple[pymunk.Body, pymunk.PivotJoint]:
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
    return control, pivot


def make_disc(space: pymunk.Space, pos, radius: float, categories: int, mask: int):
    """A unit-mass frictionless disc at ``pos`` (added to ``space``): (body, shape)."""
    body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, radius))
    body.position = tuple(pos)
    shape = pymunk.Circle(body, radius)
    shape.filter = pymunk.ShapeFilter(categories=categories, mask=mask)
    shape.friction = 0.0
    return body, shape
