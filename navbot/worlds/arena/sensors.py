"""The bots' senses: the egocentric frame and the range rays.

The frame's x axis points at the goal (at the route-hint waypoint with ``route_hint``),
y to its left. A disc has no heading, so this goal-aligned frame is the only egocentric
frame; it makes the goal direction the constant +x (free invariance: the open-space policy
is one constant action) and removes one input. Default inputs (8, all in a box): goal
distance ``min(d / distance_scale, 1)``; own velocity ``(v_x, v_y) / max_speed`` in the
frame; ``n_rays`` range sensors at angles spread over ``ray_spread_deg`` around +x. Why 8:
1 + 2 are the least a goal seeker needs; 5 rays (front, +-40 deg, +-80 deg) are the fewest
that see a pillar ahead and a wall alongside, and the case base grows with every input.
Rays are ``space.segment_query_first`` casts that only see walls (the shape filter masks
bots and the player), each ``clearance / ray_range`` clipped to [0, 1].
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

__all__ = ["basis", "cast_rays", "ray_angles"]


def basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit x axes along rows of ``d`` (+x where ``d`` is zero) and their left normals."""
    n = np.hypot(d[:, 0], d[:, 1])
    ok = n > 1e-9
    ex = np.where(ok[:, None], d / np.where(ok, n, 1.0)[:, None], [1.0, 0.0])
    return ex, np.stack([-ex[:, 1], ex[:, 0]], axis=1)


def ray_angles(n_rays: int, spread_deg: float) -> np.ndarray:
    """``n_rays`` angles spread evenly over ``spread_deg`` around the frame's +x."""
    half = math.radians(spread_deg) / 2
    return np.linspace(-half, half, n_rays) if n_rays > 1 else np.zeros(1)


def cast_rays(
    space: pymunk.Space,
    flt: pymunk.ShapeFilter,
    pos: np.ndarray,
    ex: np.ndarray,
    angles: np.ndarray,
    bot_radius: float,
    ray_range: float,
) -> np.ndarray:
    """Readings in [0, 1], shape ``(n, len(angles))``, for bots at ``pos`` facing ``ex``."""
    reach = bot_radius + ray_range
    ca, sa = np.cos(angles), np.sin(angles)
    ends_x = pos[:, :1] + reach * (ex[:, :1] * ca - ex[:, 1:] * sa)
    ends_y = pos[:, 1:] + reach * (ex[:, :1] * sa + ex[:, 1:] * ca)
    alpha = np.ones(ends_x.shape)
    query = space.segment_query_first
    for i, (px, py) in enumerate(pos.tolist()):
        exs, eys = ends_x[i].tolist(), ends_y[i].tolist()
        for k in range(len(exs)):
            hit = query((px, py), (exs[k], eys[k]), 0.0, flt)
            if hit is not None:
                alpha[i, k] = hit.alpha
    return np.clip((alpha * reach - bot_radius) / ray_range, 0.0, 1.0)
