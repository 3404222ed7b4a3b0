"""The bots' senses: the egocentric frame and the range rays.

The frame's x axis points at the goal (at the route-hint waypoint with ``route_hint``),
y to its left. A disc has no heading, so this goal-aligned frame is the only egocentric
frame; it makes the goal direction the constant +x (free invariance: the open-space policy
is one constant action) and removes one input. Default inputs (8, all in a box): goal
distance ``min(d / distance_scale, 1)``; own velocity ``(v_x, v_y) / max_speed`` in the
frame; ``n_rays`` range sensors at angles spread over ``ray_spread_deg`` around +x. Why 8:
1 + 2 are the least a goal seeker needs; 5 rays (front, +-40 deg, +-80 deg) are the fewest
that see a pillar ahead and a wall alongside, and the case base grows with every input.
The opt-in ``extra_obs`` kinds ``position`` and ``goal`` are the bot's and its goal's
world coordinates mapped onto [-1, 1]: the only inputs that are not egocentric. They tell
apart places the egocentric inputs alias (two rooms either side of a closed door, whose
detours turn opposite ways); a game knows both, and a level-specific bot may use them.
Rays are ``space.segment_query_first`` casts that only see walls (the shape filter masks
bots and the player), each ``clearance / ray_range`` clipped to [0, 1].
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from navbot.worlds.arena.terrain import GRAVITY

__all__ = [
    "basis",
    "cast_rays",
    "frame_axes",
    "observation_names",
    "observe",
    "ray_angles",
    "sweep",
]

AHEAD = 1.0  # m: where the "ahead" input reads the height rise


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
    raw = _raw_query(space)
    if raw is not None:  # one flat loop over (bot, ray) pairs, plain tuples
        k = len(angles)
        starts = [(px, py) for px, py in pos.tolist() for _ in range(k)]
        ends = list(zip(ends_x.ravel().tolist(), ends_y.ravel().tolist()))
        alpha = np.array(raw(starts, ends, flt)).reshape(ends_x.shape)
        return np.clip((alpha * reach - bot_radius) / ray_range, 0.0, 1.0)
    alpha = np.ones(ends_x.shape)
    query = space.segment_query_first
    for i, (px, py) in enumerate(pos.tolist()):
        exs, eys = ends_x[i].tolist(), ends_y[i].tolist()
        for k in range(len(exs)):
            hit = query((px, py), (exs[k], eys[k]), 0.0, flt)
            if hit is not None:
                alpha[i, k] = hit.alpha
    return np.clip((alpha * reach - bot_radius) / ray_range, 0.0, 1.0)


def _chipmunk_query(space: pymunk.Space):
    """``(query, cp_space, info, null)``: chipmunk's own first-hit segment query, the call
    under ``segment_query_first`` without its Python wrapper objects (a third of the world's
    step with 100 bots); None if this pymunk lays it out otherwise."""
    try:
        from pymunk._chipmunk import ffi, lib

        return lib.cpSpaceSegmentQueryFirst, space._space, ffi.new("cpSegmentQueryInfo *"), ffi.NULL
    except (ImportError, AttributeError):  # pragma: no cover - other pymunk layouts
        return None


def _raw_query(space: pymunk.Space):
    """``_chipmunk_query`` over lists of (start, end) points: each ray's first-hit alpha, 1
    where it hits nothing; None if this pymunk lays it out otherwise."""
    raw = _chipmunk_query(space)
    if raw is None:  # pragma: no cover - other pymunk layouts
        return None
    query, cp_space, info, null = raw

    def first_alphas(starts, ends, flt) -> list[float]:
        out = []
        for start, end in zip(starts, ends):
            out.append(1.0 if query(cp_space, start, end, 0.0, flt, info) == null else info.alpha)
        return out

    return first_alphas


def sweep(
    space: pymunk.Space,
    flt: pymunk.ShapeFilter,
    pos: np.ndarray,
    dirs: np.ndarray,
    lengths: np.ndarray,
    radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Discs of ``radius`` swept from ``pos`` along unit ``dirs`` for ``lengths`` (m): the
    distance (m) each travels to its first wall contact (inf: none within its length; 0:
    touching already) and the wall's unit normal there (pointing away from the wall)."""
    dist = np.full(len(pos), np.inf)
    normal = np.zeros((len(pos), 2))
    ends = pos + dirs * lengths[:, None]
    raw = _chipmunk_query(space)
    query, cp_space, info, null = raw if raw is not None else (None,) * 4
    for i, (start, end) in enumerate(zip(pos.tolist(), ends.tolist())):
        if query is not None:
            if query(cp_space, start, end, radius, flt, info) == null:
                continue
            alpha, nx, ny = info.alpha, info.normal.x, info.normal.y
        else:  # pragma: no cover
            hit = space.segment_query_first(start, end, radius, flt)
            if hit is None:
                continue
            alpha, (nx, ny) = hit.alpha, hit.normal
        dist[i] = alpha * float(lengths[i])
        normal[i] = nx, ny
    return dist, normal


def frame_axes(world, idx: list[int], pos=None) -> tuple[np.ndarray, np.ndarray]:
    """The frames of bots ``idx``: waypoint-aligned for discs, heading-aligned for cars
    (``pos``: their positions, when the caller has read them already)."""
    if world.config.body == "car":
        ang = np.array([world.bots[i].body.angle for i in idx], dtype=np.float64)
        ex = np.stack([np.cos(ang), np.sin(ang)], axis=1).reshape(-1, 2)
        return ex, np.stack([-ex[:, 1], ex[:, 0]], axis=1)
    if pos is None:
        pos = np.array([world.bots[i].body.position for i in idx], dtype=np.float64)
        pos = pos.reshape(-1, 2)
    return basis(world._targets(idx) - pos)


def observation_names(config) -> tuple[tuple[str, ...], np.ndarray]:
    """Input names and lower bounds (upper bounds are all 1) for an arena config."""
    if config.body == "car":
        names = ["goal_dist", "bearing", "v_fwd", "v_side"]
        low = [0.0, -1.0, -1.0, -1.0]
    else:
        names, low = ["goal_dist", "v_x", "v_y"], [0.0, -1.0, -1.0]
    names += [f"ray{k}" for k in range(config.n_rays)]
    low += [0.0] * config.n_rays
    for ch in config.extra_obs:
        if ch in ("grip", "ahead", "turn", "waypoint", "stop"):
            names.append(ch)
            low.append(_low(ch))
        else:
            names += [f"{ch}_x", f"{ch}_y"]
            low += [-1.0, -1.0]
    return tuple(names), np.array(low)


def _low(ch: str) -> float:
    """The lower bound of a one-input channel."""
    return 0.0 if ch in ("grip", "waypoint") else -1.0


def observe(world, idx: list[int]) -> np.ndarray:
    """Observations of bots ``idx`` (see the module notes and ``observation_names``)."""
    c = world.config
    bots = [world.bots[i] for i in idx]
    pos = np.array([b.body.position for b in bots], dtype=np.float64).reshape(-1, 2)
    vel = np.array([b.body.velocity for b in bots], dtype=np.float64).reshape(-1, 2)
    goals = np.array([b.goal for b in bots]).reshape(-1, 2)
    ex, ey = frame_axes(world, idx, pos)
    k = 4 if c.body == "car" else 3
    out = np.empty((len(idx), world.observation_space.dim))
    out[:, 0] = np.minimum(np.hypot(*(goals - pos).T) / c.distance_scale, 1.0)
    if c.body == "car":
        d = world._targets(idx) - pos
        out[:, 1] = np.arctan2(np.sum(d * ey, axis=1), np.sum(d * ex, axis=1)) / np.pi
    vs = c.speed_scale or c.max_speed
    out[:, k - 2] = np.clip(np.sum(vel * ex, axis=1) / vs, -1.0, 1.0)
    out[:, k - 1] = np.clip(np.sum(vel * ey, axis=1) / vs, -1.0, 1.0)
    out[:, k : k + c.n_rays] = world._rays_batch(pos, ex)
    j = k + c.n_rays
    t = world.terrain
    for ch in c.extra_obs:
        if ch == "grip":
            out[:, j] = np.clip(t.surface_at(pos)[0], 0.0, 1.0)
        elif ch == "turn":
            far = np.array([world.far_point(i) for i in idx]).reshape(-1, 2) - pos
            out[:, j] = np.arctan2(np.sum(far * ey, axis=1), np.sum(far * ex, axis=1)) / np.pi
        elif ch in ("waypoint", "stop"):
            dw = np.hypot(*(world._targets(idx) - pos).T)
            if ch == "stop":  # room left at the waypoint after braking at the grip under the bot
                v = np.maximum(np.sum(vel * ex, axis=1), 0.0)
                b = t.braking(t.surface_at(pos)[0], c.max_accel)
                dw = dw - v * v / (2 * b)
            out[:, j] = np.clip(dw / c.distance_scale, _low(ch), 1.0)
        elif ch == "ahead":
            rise = t.height(pos + AHEAD * ex) - t.height(pos)
            out[:, j] = np.clip(rise / (2 * AHEAD), -1.0, 1.0)
        elif ch in ("position", "goal"):  # world frame, the arena mapped onto [-1, 1]^2
            xy = pos if ch == "position" else goals
            out[:, j] = np.clip(2 * xy[:, 0] / world.width - 1, -1.0, 1.0)
            out[:, j + 1] = np.clip(2 * xy[:, 1] / world.height - 1, -1.0, 1.0)
            j += 1
        else:
            if ch == "slope":
                v, scale = t.slope_accel(pos), 2 * GRAVITY
            else:
                v, scale = t.current_at(pos), c.max_speed
            out[:, j] = np.clip(np.sum(v * ex, axis=1) / scale, -1.0, 1.0)
            out[:, j + 1] = np.clip(np.sum(v * ey, axis=1) / scale, -1.0, 1.0)
            j += 1
        j += 1
    return out
