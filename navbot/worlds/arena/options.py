"""Hand-written local options the learner chooses among (``control = "options"``).

The hierarchical controller's learned part: the grid route gives the waypoint (``route_hint``,
the taut ``hint_sight`` waypoint), and at every decision NavBrain picks one of these options
(a ``Discrete`` action). Each option is a plain rule that turns the waypoint into the body's
command; nothing here learns. Option 0 is waypoint chasing, the fastest policy there is on
open ground, so the learner starts at its speed (an unseen state's values are all equal and
the greedy choice is the first one) and only has to learn where chasing crashes or overshoots.

Disc options, in the waypoint frame (x at the waypoint), as the action ``(a_x, a_y)``:

- ``chase``: full speed at the waypoint, ``(1, 0)``;
- ``ease``: half speed at it;
- ``hold``: keep the current speed along x and kill the sideways drift (all the grip goes
  into turning the velocity, none into speeding up: ice corners);
- ``brake``: a zero command (all the grip stops the bot);
- ``avoid``: chase plus the A*+steering's push away from walls along the rays;
- ``arrive``: at the waypoint able to stop there: ``sqrt(2 b d)`` for the distance ``d``
  left, ``b`` the grip under the bot (capped at the top speed: on ground, beyond 0.4 m
  from the waypoint, that is chasing);
- ``corner``: at the waypoint, slow enough for the turn to the next one: the speed of a
  turn of angle ``a``, ``(1 - a / pi)`` of the top speed, plus what braking at
  ``b`` sheds over the distance ``d`` left, ``sqrt(v_c^2 + 2 b d)``, where ``b`` is
  ``CORNER_BRAKE`` of the grip under the bot (``max_accel`` times the surface's grip);
- ``rush``: arrive planned at ``RUSH_BRAKE`` (twice) the grip: ``sqrt(2)`` times arrive's
  speed, so it overshoots the waypoint by at most its distance (bounded regret).

The **shield** (``shield = true``, discs) is a hand-written safety layer under the options:
at every decision it sweeps each bot's disc (``SWEEP_PAD`` wider) along its velocity, along
that velocity's slide past the first wall, and along the velocity the chosen option's
command reaches in one decision; where a wall is nearer (along its normal) than the bot can
stop at the grip under it after one more decision of accelerating into it, the chosen
option is overridden: the bot keeps its speed along the wall and spends all its grip on the
speed into it. The learner still chooses everywhere and learns from the shielded outcome;
``Arena.shield_stats`` counts (overridden, decisions). Not for cars: braking with the
steering kept, measured on the rink (2 seeds), lost goals and added contacts.

Car options, as ``(throttle, steer)`` from ``car_controls`` aimed at the waypoint: ``chase``
(full throttle, pure pursuit), ``corner`` (as above), ``ease`` (half the top speed),
``hold`` (coast: zero throttle), ``brake`` (full brake), ``avoid`` (the wall push as above).
"""

from __future__ import annotations

import math

import numpy as np

from navbot.spaces import check_array
from navbot.worlds.arena.sensors import sweep

__all__ = ["DEFAULT_OPTIONS", "OPTIONS", "body_actions", "held_steps", "option_actions"]

OPTIONS = ("chase", "corner", "ease", "hold", "brake", "avoid", "arrive", "rush")
CHASE, CORNER, EASE, HOLD, BRAKE, AVOID, ARRIVE, RUSH = range(len(OPTIONS))
DEFAULT_OPTIONS = OPTIONS[:6]  # the options a config gets unless it lists its own

CORNER_BRAKE = 0.8  # the corner option plans its braking at this fraction of the grip under it
AVOID_RANGE = 1.0  # m: walls nearer than this along a ray push the avoid option away
AVOID_GAIN = 1.0  # push at zero clearance, in units of the top speed
ARRIVE_BRAKE = 1.0  # arrive brakes at the full grip (the shield keeps the margin)
RUSH_BRAKE = 2.0  # rush: arrive planned at twice the grip (overshoots by at most the distance)
SWEEP_PAD = 0.05  # m: the shield sweeps a disc this much wider than the bot (a near miss
# at speed becomes a contact once the velocity turns toward the waypoint past the obstacle)


def body_actions(world, actions) -> tuple[np.ndarray, np.ndarray | None]:
    """(the body actions, the chosen options or None) of a step's ``actions``: option
    indices ``(n_bots,)`` with ``control = "options"``, else (or also) body actions."""
    n = len(world.bots)
    chosen = None
    if world.config.control == "options" and np.ndim(actions) == 1:
        a = np.asarray(actions)
        k = len(world.config.options)
        if not np.issubdtype(a.dtype, np.integer) or a.shape != (n,) or a.min() < 0 or a.max() >= k:
            raise ValueError(f"option actions must be {n} integers in [0, {k}), got {a!r}")
        chosen = a
        actions = option_actions(world, chosen)
    acts = check_array("actions", actions)
    if acts.shape != (n, 2):
        raise ValueError(f"actions must have shape ({n}, 2), got {acts.shape}")
    return acts, chosen


def held_steps(world, options, k: int):
    """``k`` control steps of ``world`` with the option indices ``options`` held (each step
    re-runs the option's rule and the shield; ``option_hold``): (rewards summed over them,
    terminated, truncated, events, final_obs). A bot whose goal ends mid-hold returns that
    goal's outcome and drives option 0 on its next goal for the rest of the hold (those steps
    are rewarded to no decision)."""
    n = len(world.bots)
    opts = np.asarray(options)
    rewards = np.zeros(n)
    terminated = np.zeros(n, dtype=bool)
    truncated = np.zeros(n, dtype=bool)
    final_obs = np.zeros((n, world.observation_space.dim))
    events: list[dict] = []
    ended = np.zeros(n, dtype=bool)
    for _ in range(k):
        r, te, tr, ev, fo = world._control_step(np.where(ended, 0, opts))
        rewards += np.where(ended, 0.0, r)
        new_tr = tr & ~ended
        final_obs[new_tr] = fo[new_tr]
        terminated |= te & ~ended
        truncated |= new_tr
        events += ev
        ended |= te | tr
    return rewards, terminated, truncated, events, final_obs


def option_actions(world, options: np.ndarray) -> np.ndarray:
    """The body actions, shape ``(n_bots, 2)``, of one index into ``config.options`` per bot."""
    n = len(world.bots)
    pos = world.positions()
    tgt = world._targets(range(n))
    d = tgt - pos
    norm = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    ex = d / norm[:, None]
    t = world.terrain
    ground = t.surface_at(pos)  # (grip, top-speed factor), once for the options and the shield
    top = ground[1] * t.engine
    brake = t.braking(ground[0], world.config.max_accel)
    code = np.array([OPTIONS.index(o) for o in world.config.options])[options]
    if world.config.body == "car":
        out = _car_actions(world, code, pos, tgt, ex, norm, ground, brake)
    else:
        out = _disc_actions(world, code, pos, tgt, ex, norm, top, ground, brake)
    if world.config.shield:
        _shield(world, out, pos, ex, top, brake)
    return np.clip(out, -1.0, 1.0)


def _contact_margin(world, pos, vel, b) -> tuple[np.ndarray, np.ndarray]:
    """Per bot: (the normal gap to a wall its velocity ``vel`` sweeps into minus what it
    needs to stop short of it, in m (inf: no such wall), and the shield's velocity: ``vel``
    without its components into the walls it cannot stop for). "Needs to stop": one more
    decision accelerating into the wall at the braking ``b`` the grip under it allows, then
    braking at ``b``. Two sweeps: along the velocity, then along it without its component
    into the first wall (the slide along the first wall would meet a second one the first
    hit hides)."""
    m1, n1 = _sweep_margin(world, pos, vel, b)
    u = np.where(np.isfinite(m1)[:, None], _along_wall(vel, n1), vel)
    m2, n2 = _sweep_margin(world, pos, u, b)
    m2 = np.where(np.isfinite(m1), m2, np.inf)
    safe = np.where((m1 < 0)[:, None], _along_wall(vel, n1), vel)
    safe = np.where((m2 < 0)[:, None], _along_wall(safe, n2), safe)
    return np.minimum(m1, m2), safe


def _sweep_margin(world, pos, vel, b) -> tuple[np.ndarray, np.ndarray]:
    """(gap minus stopping need, the wall's normal) of one sweep along ``vel``."""
    c = world.config
    T = world.control_dt
    s = np.hypot(vel[:, 0], vel[:, 1])
    margin = np.full(len(pos), np.inf)
    nrm = np.zeros((len(pos), 2))
    moving = np.flatnonzero(s > 1e-3)
    if moving.size == 0:
        return margin, nrm
    sm, bm = s[moving], b[moving]
    reach = sm * T + (sm + bm * T) ** 2 / (2 * bm) + c.shield_margin + 0.5
    dirs = vel[moving] / sm[:, None]
    radius = c.bot_radius + SWEEP_PAD
    dist, n = sweep(world.space, world._ray_filter, pos[moving], dirs, reach, radius)
    vn = -np.sum(vel[moving] * n, axis=1)  # speed into the wall
    hit = np.isfinite(dist) & (vn > 1e-6)
    vn = np.maximum(vn, 0.0)
    gap = np.where(hit, dist, 0.0) * vn / sm
    need = vn * T + 0.5 * bm * T * T + (vn + bm * T) ** 2 / (2 * bm) + c.shield_margin
    margin[moving] = np.where(hit, gap - need, np.inf)
    nrm[moving] = n
    return margin, nrm


def _shield(world, out, pos, ex, top, b) -> None:
    """Override ``out`` (in place) for the bots the shield stops (see the module notes);
    ``b``: the braking the grip under each bot allows."""
    c = world.config
    vel = world.velocities()
    margin, safe = _contact_margin(world, pos, vel, b)
    live = np.array([not b.idle for b in world.bots])
    # the velocity the chosen command reaches in one decision: into a wall the velocity misses?
    a = np.clip(out, -1.0, 1.0)
    cmd = (a[:, :1] * ex + a[:, 1:] * np.stack([-ex[:, 1], ex[:, 0]], axis=1)) * c.max_speed
    cmd *= (top / np.maximum(np.hypot(cmd[:, 0], cmd[:, 1]) / c.max_speed, 1.0))[:, None]
    dv = cmd - vel
    room = b * world.control_dt
    nxt = vel + dv * np.minimum(1.0, room / np.maximum(np.hypot(*dv.T), 1e-12))[:, None]
    m3, cmd_safe = _contact_margin(world, pos, nxt, b)
    by_cmd = (m3 < 0) & (margin >= 0)
    safe = np.where(by_cmd[:, None], cmd_safe - nxt + cmd, safe)
    margin = np.minimum(margin, m3)
    hit = (margin < 0) & live
    world.shield_stats[0] += int(hit.sum())
    world.shield_stats[1] += int(live.sum())
    if not hit.any():
        return
    u = safe / (c.max_speed * top[:, None])
    out[hit, 0] = np.sum(u * ex, axis=1)[hit]
    out[hit, 1] = (u[:, 1] * ex[:, 0] - u[:, 0] * ex[:, 1])[hit]


def _disc_actions(world, code, pos, tgt, ex, norm, top, ground, brake) -> np.ndarray:
    """Disc options as actions in the waypoint frame, vectorized except ``corner``."""
    vmax = world.config.max_speed
    out = np.zeros((len(code), 2))
    out[code == CHASE, 0] = 1.0
    out[code == EASE, 0] = 0.5
    hold = np.flatnonzero(code == HOLD).tolist()
    vel = world.velocities() if hold else None
    for i in hold:
        out[i, 0] = max(float(vel[i] @ ex[i]) / (vmax * float(top[i])), 0.0)
    for i in np.flatnonzero((code == ARRIVE) | (code == RUSH)).tolist():
        f = RUSH_BRAKE if code[i] == RUSH else 1.0
        v = _arrive_speed(float(brake[i]), float(norm[i]), f)
        out[i, 0] = min(v / (vmax * top[i]), 1.0)
    for i in np.flatnonzero(code == CORNER).tolist():
        v = _corner_speed(world, i, pos[i], tgt[i], float(norm[i]), ground)
        out[i, 0] = v / (vmax * top[i])
    avoid = np.flatnonzero(code == AVOID)
    if avoid.size:
        e = ex[avoid]
        p = _pushes(world, world._rays_batch(pos[avoid], e), e)
        out[avoid, 0] = [1.0 + float(pk @ ek) for pk, ek in zip(p, e)]
        out[avoid, 1] = p[:, 0] * -e[:, 1] + p[:, 1] * e[:, 0]
    return out


def _car_actions(world, code, pos, tgt, ex, norm, ground, brake) -> np.ndarray:
    """Car options as (throttle, steer) from ``car_controls``, one bot at a time."""
    from navbot.planning.steering import car_controls

    vmax = world.config.max_speed
    out = np.zeros((len(code), 2))
    avoid = np.flatnonzero(code == AVOID)
    pushes = _pushes(world, world._rays_batch(pos[avoid], ex[avoid]), ex[avoid])
    for i, k in enumerate(code.tolist()):
        e = ex[i]
        if k == CHASE:
            out[i] = car_controls(world, i, e * vmax * 2, 2.0)  # capped at twice the top
        elif k == AVOID:
            push = pushes[int(np.searchsorted(avoid, i))]
            out[i] = car_controls(world, i, e * vmax + push * vmax, 2.0)
        elif k == CORNER:
            v = _corner_speed(world, i, pos[i], tgt[i], float(norm[i]), ground)
            out[i] = car_controls(world, i, e * v, 2.0)
        elif k == EASE:
            out[i] = car_controls(world, i, e * vmax * 0.5, 2.0)
        elif k in (ARRIVE, RUSH):
            v = _arrive_speed(float(brake[i]), float(norm[i]), RUSH_BRAKE if k == RUSH else 1.0)
            out[i] = car_controls(world, i, e * v, 2.0)
        else:
            steer = car_controls(world, i, e * vmax, 2.0)[1]
            out[i] = (0.0 if k == HOLD else -1.0, steer)
    return out


def _pushes(world, rays: np.ndarray, ex: np.ndarray) -> np.ndarray:
    """The steering baseline's wall push (units of the top speed) from each row of rays."""
    push = np.zeros((len(rays), 2))
    clear = rays * world.config.ray_range
    for k, ang in enumerate(world.ray_angles.tolist()):
        ca, sa = math.cos(ang), math.sin(ang)
        w = np.where(clear[:, k] < AVOID_RANGE, AVOID_GAIN * (1.0 - clear[:, k] / AVOID_RANGE), 0)
        push[:, 0] -= (ex[:, 0] * ca - ex[:, 1] * sa) * w
        push[:, 1] -= (ex[:, 0] * sa + ex[:, 1] * ca) * w
    return push


def _corner_speed(world, i: int, pos, way, dist: float, ground) -> float:
    """The corner option's speed (m/s) for bot ``i`` at ``pos`` heading for ``way``;
    ``ground``: ``surface_at``'s (grip, top-speed factor) of every bot."""
    b = world.bots[i]
    grip, top = float(ground[0][i]), float(ground[1][i])
    eng = world.terrain.engine
    vtop = world.config.max_speed * top * eng
    brake = CORNER_BRAKE * world.config.max_accel * grip * eng
    if float(np.hypot(*(b.goal - way))) < 1e-9:
        return vtop  # the goal is the waypoint: only touched, never turned at
    nxt = world.nav.hint_point(b.goal, way) - way
    n = float(np.hypot(*nxt))
    if n < 1e-9 or dist < 1e-9:
        return vtop
    cos = float((way - pos) @ nxt) / (dist * n)
    turn = math.acos(max(-1.0, min(1.0, cos)))
    v_c = vtop * (1.0 - turn / math.pi)
    return min(vtop, math.sqrt(v_c * v_c + 2.0 * brake * dist))


def _along_wall(vel: np.ndarray, nrm: np.ndarray) -> np.ndarray:
    """``vel`` without its component into the walls of unit normals ``nrm``."""
    vn = np.maximum(-np.sum(vel * nrm, axis=1), 0.0)
    return vel + vn[:, None] * nrm


def _arrive_speed(brake: float, dist: float, factor: float = 1.0) -> float:
    """The arrive option's speed (m/s): able to stop within ``dist`` braking at
    ``ARRIVE_BRAKE`` of the braking ``brake`` the grip allows (times ``factor``: rush)."""
    b = factor * ARRIVE_BRAKE * brake
    return math.sqrt(2.0 * b * dist)
