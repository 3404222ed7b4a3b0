"""The navigation arena: top-down pymunk bots that chase goals which keep changing.

Bodies, frame and senses
    See ``bodies`` (discs on a kinematic control body: desired-velocity command, bounded
    force = acceleration limit = ground grip) and ``sensors`` (the goal- or waypoint-aligned
    frame, range rays). The action is a 2-D desired velocity in ``[-1, 1]^2`` (times
    ``max_speed``, norm-clipped) in the bot frame: a holonomic disc has no heading to turn.
Reward (per control step of ``control_every`` physics frames)
    ``progress / (max_speed * dt) - time_cost``: progress is the decrease of the geodesic
    distance to the goal (a grid distance field, bilinear between cells; ``euclidean`` is
    the alternative), so full speed along the shortest route earns about 1 per step;
    plus ``reward_collision`` per new wall contact, plus ``reward_goal`` on reaching it.
    With ``gamma < 1`` the discounted sum of progress favours getting there sooner.
    ``time_cost`` defaults to 0: with a cost of 1 per step every reward is <= 0, the
    learner's optimistic ``q_default = 0`` makes each untried action of each new case look
    best, and one bot tried them all for minutes (success 35% vs 100% after 4 simulated
    minutes on ``pillars``, one seed; see docs/notes/issue-6.md).
Goals (continuous episodes)
    A bot reaches its goal when its centre passes within ``goal_radius`` of it (checked on
    the segment travelled during the control step): ``terminated`` for that bot, and a new
    goal appears at once. A goal times out after ``timeout_factor`` times its lower bound
    (``(shortest-path length - goal_radius) / max_speed``, times the engine factor's inverse
    after ``set_engine``) and moves: ``truncated``. With
    ``goal_mode = "follow"`` every goal tracks the player body (no timeout, no bound).
    ``goal_provider`` can replace the random goal sampler (the evaluation uses fixed pairs).
Changes mid-run
    ``set_door(name, open)``, ``move_obstacle(name, center)``, ``toggle(name)``: the static
    shapes, the planning grid and the distance fields are rebuilt; goals that became
    unreachable move (``truncated``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import asdict

import numpy as np
import pymunk

from navbot.spaces import Box, Discrete, check_array
from navbot.worlds.arena.bodies import (
    BOT_TYPE,
    CAT_BOT,
    CAT_PLAYER,
    CAT_WALL,
    WALL_TYPE,
    Bot,
    control_pair,
    drive_cars,
    drive_discs,
    make_disc,
)
from navbot.worlds.arena.changes import LayoutChanges
from navbot.worlds.arena.config import ArenaConfig
from navbot.worlds.arena.navgrid import NavGrid
from navbot.worlds.arena.options import body_actions, held_steps
from navbot.worlds.arena.sensors import (
    basis,
    cast_rays,
    observation_names,
    observe,
    ray_angles,
)
from navbot.worlds.arena.terrain import Terrain
from navbot.worlds.arena_layouts import clearance, get_layout

__all__ = ["Arena"]


class Arena(LayoutChanges):
    """``n_bots`` bots in one pymunk space; ``step`` takes one action per bot."""

    name = "arena"

    def __init__(self, config: ArenaConfig | dict | None = None, seed: int = 0, **kwargs):
        if isinstance(config, dict) or config is None:
            from navbot.config import config_from_dict

            config = config_from_dict(ArenaConfig, {**(config or {}), **kwargs}, "arena config")
        elif kwargs:
            raise ValueError(f"pass either an ArenaConfig or keyword options, not both: {kwargs}")
        self.config = c = config
        self._layout0 = get_layout(c.layout)
        self.layout = self._layout0
        self.width, self.height = self.layout["size"]
        names, low = observation_names(c)
        self.observation_space = Box(low, np.ones(len(low)), names)
        act_names = ("throttle", "steer") if c.body == "car" else ("v_x", "v_y")
        self.body_action_space = Box(-np.ones(2), np.ones(2), act_names)
        self.action_space: Box | Discrete = (
            Discrete(len(c.options)) if c.control == "options" else self.body_action_space
        )
        self.ray_angles = ray_angles(c.n_rays, c.ray_spread_deg)
        self.dt = 1.0 / c.physics_hz
        self.control_dt = c.control_every * self.dt
        # simulated seconds one ``step`` spans (a held option's k control steps; the config
        # refuses a hold without control = "options")
        self.decision_dt = self.control_dt * c.option_hold
        self.goal_provider: Callable | None = None
        self.seed = int(seed)
        self.reset(seed)

    # -- building -----------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Build a fresh space (bots at their spawns, new goals); return the observations."""
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        c = self.config
        self.layout = copy.deepcopy(self._layout0)
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.on_collision(BOT_TYPE, WALL_TYPE, begin=self._on_contact)
        self._ray_filter = pymunk.ShapeFilter(mask=CAT_WALL)
        self.frame = 0
        self.goal_count = 0
        self.shield_stats = np.zeros(2, dtype=np.int64)  # (overridden, decisions)
        self.records: list[dict] = []
        self.changes: list[dict] = []
        self._static: dict[str, list] = {}
        self.nav = NavGrid(self.width, self.height, c)
        self.terrain = Terrain(self.layout.get("terrain"))
        w, h = self.width, self.height
        edges = [((0, 0), (w, 0)), ((w, 0), (w, h)), ((w, h), (0, h)), ((0, h), (0, 0))]
        segs = [pymunk.Segment(self.space.static_body, a, b, 0.05) for a, b in edges]
        self._add_static("__edges__", segs)
        for item in self.layout["boxes"]:
            shapes = [] if item["hidden"] else [self._box_shape(item["rect"])]
            self._add_static(item["name"], shapes)
        for item in self.layout["circles"]:
            self._add_static(item["name"], [] if item["hidden"] else [self._circle_shape(item)])
        for item in self.layout["doors"]:
            self._add_static(item["name"], [] if item["open"] else [self._box_shape(item["rect"])])
        self._rebuild_grid()
        self.player_body = self._make_player() if c.player else None
        self.player_control = None if self.player_body is None else self._player_control
        spawns = self._spawns()
        self.bots: list[Bot] = []
        self._shape_bot: dict[pymunk.Shape, int] = {}
        for i, p in enumerate(spawns):
            self.bots.append(self._make_bot(i, p))
        if c.body == "car":  # parked facing a random way
            for b in self.bots:
                b.body.angle = float(self.rng.uniform(-math.pi, math.pi))
                b.control.angle = b.body.angle
        for i in range(c.n_bots):
            self._new_goal(i)
        return self.observe()

    def _make_bot(self, i: int, pos) -> Bot:
        c = self.config
        mask = CAT_WALL | CAT_PLAYER | (CAT_BOT if c.bot_collisions else 0)
        body, shape = make_disc(self.space, pos, c.bot_radius, CAT_BOT, mask)
        shape.collision_type = BOT_TYPE
        shape.elasticity = 0.0
        self.space.add(body, shape)
        control, pivot, gear = control_pair(self.space, body, c.max_accel)
        if c.body == "car":
            gear.max_force = body.moment * 60.0  # the heading follows the steering closely
        self._shape_bot[shape] = i
        pos = np.array(pos, dtype=np.float64)
        return Bot(body, shape, control, pos.copy(), prev_pos=pos.copy(), pivot=pivot, gear=gear)

    def _make_player(self) -> pymunk.Body:
        c = self.config
        pos = self._sample_free(c.bot_radius + 0.2)
        body, shape = make_disc(self.space, pos, c.bot_radius, CAT_PLAYER, CAT_WALL | CAT_BOT)
        self.space.add(body, shape)
        self._player_control, _, _ = control_pair(self.space, body, 2 * c.max_accel)
        return body

    def _spawns(self) -> list[np.ndarray]:
        c = self.config
        if c.spawn is None:
            return [self._sample_free(c.bot_radius + 0.2) for _ in range(c.n_bots)]
        if not isinstance(c.spawn, list | tuple) or len(c.spawn) != c.n_bots:
            raise ValueError(f"arena spawn must list {c.n_bots} [x, y] positions, got {c.spawn!r}")
        out = []
        for i, p in enumerate(c.spawn):
            p = check_array(f"spawn[{i}]", p, (2,))
            if not (0 <= p[0] <= self.width and 0 <= p[1] <= self.height):
                raise ValueError(f"bot {i} spawn {p.tolist()} lies outside the arena")
            cl = float(clearance(self.layout, p[None])[0])
            if cl < c.bot_radius:
                raise ValueError(
                    f"bot {i} spawned at {p.tolist()} overlaps an obstacle "
                    f"(clearance {cl:.3f} m < bot radius {c.bot_radius} m)"
                )
            out.append(p)
        return out

    def _sample_free(self, min_clearance: float) -> np.ndarray:
        for _ in range(1000):
            p = self.rng.uniform([0, 0], [self.width, self.height])
            if clearance(self.layout, p[None])[0] >= min_clearance:
                return p
        raise ValueError(f"no free position with clearance {min_clearance} m in this layout")

    # -- planning grid (navgrid.NavGrid) ---------------------------------------------------
    @property
    def grid(self):
        """The inflated occupancy grid (``navbot.planning.astar.Grid``)."""
        return self.nav.grid

    @property
    def _labels(self) -> np.ndarray:
        return self.nav.labels

    def _rebuild_grid(self) -> None:
        self.nav.rebuild(self.layout)

    def _free_cell_near(self, xy) -> tuple[int, int]:
        return self.nav.free_cell_near(xy)

    def _field(self, goal_xy) -> tuple[np.ndarray, np.ndarray]:
        return self.nav.field(goal_xy)

    def geodesic(self, goal_xy, xy) -> float:
        """Grid distance (m) from ``xy`` to a goal at ``goal_xy``, bilinear between cells."""
        return self.nav.geodesic(goal_xy, xy)

    def shortest_path(self, start_xy, goal_xy) -> list[np.ndarray] | None:
        """A taut shortest route (world points), or None when unreachable."""
        return self.nav.shortest_path(start_xy, goal_xy)

    def lower_bound(self, start_xy, goal_xy) -> float:
        """``(shortest-path length - goal_radius) / (max_speed * engine)`` in seconds (inf:
        unreachable): the bot's top speed on plain ground now, so a weakened engine's level
        can be regained; surfaces keep the nominal speed (ice's is reached only on straights)."""
        top = self.config.max_speed * self.terrain.engine
        return self.nav.lower_bound(start_xy, goal_xy, top)

    # -- goals -----------------------------------------------------------------------------
    def check_goal(self, goal_xy) -> np.ndarray:
        """Validate a goal point: inside the arena and reachable by a bot's centre."""
        g = check_array("goal", goal_xy, (2,))
        if not (0 <= g[0] <= self.width and 0 <= g[1] <= self.height):
            raise ValueError(
                f"goal {g.tolist()} lies outside the {self.width} x {self.height} arena"
            )
        cl = float(clearance(self.layout, g[None])[0])
        if self.grid.blocked[self.grid.cell_of(g)]:
            raise ValueError(
                f"goal {g.tolist()} lies inside or too close to an obstacle "
                f"(clearance {cl:.3f} m < {self.config.bot_radius + self.config.plan_margin} m)"
            )
        return g

    def set_goal(self, i: int, goal_xy, moving: bool = False) -> None:
        """Give bot ``i`` a new goal now (``moving``: no timeout, no lower bound)."""
        b = self.bots[self._bot_index(i)]
        g = self.check_goal(goal_xy)
        pos = np.array(b.body.position)
        b.goal = g
        b.idle = False
        b.goal_t0 = self.frame
        b.goal_contacts = 0
        self.goal_count += 1
        b.goal_id = self.goal_count
        if moving:
            b.lower_bound, b.timeout = math.nan, math.inf
        else:
            lb = self.lower_bound(pos, g)
            if not math.isfinite(lb):
                raise ValueError(f"goal {g.tolist()} cannot be reached from {pos.tolist()}")
            b.lower_bound = lb
            b.timeout = max(self.config.timeout_factor * lb, 1.0)
        b.dist = self._distance(g, pos)

    def place(self, i: int, pos, goal_xy) -> None:
        """Teleport bot ``i`` to ``pos`` at rest and give it ``goal_xy`` (a truncation)."""
        b = self.bots[self._bot_index(i)]
        p = check_array("position", pos, (2,))
        cl = float(clearance(self.layout, p[None])[0])
        if cl < self.config.bot_radius:
            raise ValueError(f"cannot place bot {i} at {p.tolist()}: overlaps an obstacle")
        b.body.position = tuple(p)
        b.body.velocity = (0.0, 0.0)
        b.control.velocity = (0.0, 0.0)
        b.prev_pos = p.copy()
        self.space.reindex_shapes_for_body(b.body)
        self.set_goal(i, goal_xy)
        if self.config.body == "car":  # parked facing along the route
            d = self.nav.hint_point(b.goal, p) - p
            b.body.angle = b.control.angle = math.atan2(d[1], d[0])
            b.body.angular_velocity = b.control.angular_velocity = 0.0

    def _bot_index(self, i) -> int:
        if (
            isinstance(i, bool)
            or not isinstance(i, int | np.integer)
            or not 0 <= i < len(self.bots)
        ):
            raise ValueError(f"bot index must be an integer in [0, {len(self.bots)}), got {i!r}")
        return int(i)

    def sample_goal(self, pos) -> np.ndarray:
        """A random reachable goal at least ``goal_min_dist`` from ``pos``."""
        c = self.config
        start = self._free_cell_near(pos)
        lab = self._labels[start]
        min_d = c.goal_min_dist
        for k in range(400):
            if k == 200:
                min_d = c.goal_min_dist / 2  # small or cut-off regions
            g = self.rng.uniform([0, 0], [self.width, self.height])
            cell = self.grid.cell_of(g)
            if self.grid.blocked[cell] or self._labels[cell] != lab:
                continue
            if np.linalg.norm(g - np.asarray(pos)) >= min_d:
                return g
        raise ValueError(f"no reachable goal found from {np.asarray(pos).tolist()}")

    def _new_goal(self, i: int) -> None:
        b = self.bots[i]
        pos = np.array(b.body.position)
        if self.config.goal_mode == "follow":
            self.set_goal(i, self._player_goal(), moving=True)
            return
        if self.goal_provider is not None:
            nxt = self.goal_provider(i, self)
            if nxt is None:
                b.idle = True
                self._target_cache = None
                b.control.velocity = (0.0, 0.0)
                return
            start, goal = nxt
            if start is None:
                self.set_goal(i, goal)
            else:
                self.place(i, start, goal)
            return
        self.set_goal(i, self.sample_goal(pos))

    def _player_goal(self) -> np.ndarray:
        p = np.array(self.player_body.position)
        cell = self._free_cell_near(p)
        return p if not self.grid.blocked[self.grid.cell_of(p)] else self.grid.centre(cell)

    def _distance(self, goal, pos) -> float:
        if self.config.progress == "euclidean":
            return float(np.linalg.norm(np.asarray(goal) - np.asarray(pos)))
        return self.geodesic(goal, pos)

    # -- stepping ------------------------------------------------------------------------
    def _on_contact(self, arbiter, space, data) -> None:
        for s in arbiter.shapes:
            i = self._shape_bot.get(s)
            if i is not None:
                self.bots[i].contacts += 1

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset."""
        return self.frame * self.dt

    def frame_basis(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """The bot frame's unit axes: x toward the goal or hint waypoint (a car: along its
        heading), y to its left."""
        b = self.bots[i]
        if self.config.body == "car":
            ex = np.array([math.cos(b.body.angle), math.sin(b.body.angle)])
            return ex, np.array([-ex[1], ex[0]])
        pos = np.array(b.body.position)
        target = b.goal
        if self.config.route_hint and not b.idle:
            target = self.hint_point(i)
        d = target - pos
        n = float(np.hypot(d[0], d[1]))
        ex = d / n if n > 1e-9 else np.array([1.0, 0.0])
        return ex, np.array([-ex[1], ex[0]])

    def far_point(self, i: int) -> np.ndarray:
        """The route point about 3 m (three hint waypoints) ahead of bot ``i``."""
        b = self.bots[i]
        return self.nav.far_point(b.goal, np.array(b.body.position))

    def target_point(self, i: int) -> np.ndarray:
        """What bot ``i`` steers for: the hint waypoint with ``route_hint``, else its goal."""
        return self._targets([i])[0]

    def hint_point(self, i: int) -> np.ndarray:
        """The route-hint waypoint: ``hint_lookahead`` cells ahead on the grid route."""
        b = self.bots[i]
        return self.nav.hint_point(b.goal, np.array(b.body.position))

    def _velocities_for(self, pos: np.ndarray, acts: np.ndarray) -> np.ndarray:
        ex, ey = basis(self._targets(range(len(self.bots))) - pos)
        v = (acts[:, :1] * ex + acts[:, 1:] * ey) * self.config.max_speed
        n = np.hypot(v[:, 0], v[:, 1])
        scale = np.where(n > self.config.max_speed, self.config.max_speed / np.maximum(n, 1e-12), 1)
        return v * scale[:, None]

    def _disc_only(self, what: str) -> None:
        if self.config.body != "disc":
            raise ValueError(f"{what} needs body = 'disc' (a car's action is throttle, steer)")

    def action_to_velocity(self, i: int, action) -> np.ndarray:
        """World-frame desired velocity (m/s) for bot ``i``'s action."""
        self._disc_only("action_to_velocity")
        ex, ey = self.frame_basis(i)
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        v = (a[0] * ex + a[1] * ey) * self.config.max_speed
        n = float(np.hypot(v[0], v[1]))
        if n > self.config.max_speed:
            v *= self.config.max_speed / n
        return v

    def velocity_to_action(self, i: int, v_world) -> np.ndarray:
        """The action that asks bot ``i`` for world velocity ``v_world`` (the inverse map)."""
        self._disc_only("velocity_to_action")
        ex, ey = self.frame_basis(i)
        v = np.asarray(v_world, dtype=np.float64) / self.config.max_speed
        return np.clip(np.array([v @ ex, v @ ey]), -1.0, 1.0)

    def _targets(self, idx) -> np.ndarray:
        """What bots ``idx`` steer for. With the route hint all bots' targets are cached
        until the next physics frame, goal or layout change (a step reads them up to three
        times: options, command and observation); bodies moved by hand bypass it."""
        hint = self.config.route_hint
        if not hint:
            return np.array([self.bots[i].goal for i in idx]).reshape(-1, 2)
        key = (self.frame, self.goal_count, len(self.changes))
        cache = getattr(self, "_target_cache", None)
        if cache is None or cache[0] != key:
            bots = self.bots
            pts = [b.goal if b.idle else self.hint_point(i) for i, b in enumerate(bots)]
            cache = self._target_cache = (key, np.array(pts).reshape(-1, 2))
        return cache[1][list(idx)].reshape(-1, 2)

    def observe(self, idx: list[int] | None = None) -> np.ndarray:
        """Observations of all bots (or of bots ``idx``), shape ``(n, observation dim)``."""
        return observe(self, list(range(len(self.bots))) if idx is None else list(idx))

    def _rays_batch(self, pos: np.ndarray, ex: np.ndarray) -> np.ndarray:
        c = self.config
        return cast_rays(
            self.space, self._ray_filter, pos, ex, self.ray_angles, c.bot_radius, c.ray_range
        )

    def rays(self, pos, ex) -> np.ndarray:
        """Range readings in [0, 1] for rays at ``ray_angles`` around unit direction ``ex``."""
        p = check_array("ray origin", pos, (2,))
        e = check_array("ray direction", ex, (2,))
        return self._rays_batch(p[None], e[None] / max(float(np.hypot(*e)), 1e-12))[0]

    def step(self, actions):
        """One control step for every bot.

        ``actions``: shape ``(n_bots, 2)`` in the body's action box (clipped), or with
        ``control = "options"`` also ``(n_bots,)`` option indices. Returns
        ``(obs, rewards, terminated, truncated, info)``; ``terminated[i]``: bot ``i`` reached
        its goal (a new one is in ``obs[i]``); ``truncated[i]``: its goal timed out and moved,
        or the layout change made it unreachable. ``info["events"]`` lists finished goals;
        ``info["final_obs"][i]`` is bot ``i``'s observation of its old goal when truncated.

        With ``option_hold = k > 1``, option indices are held for ``k`` control steps
        (``options.held_steps``).
        """
        c = self.config
        if c.option_hold > 1 and np.ndim(actions) == 1:
            out = held_steps(self, actions, c.option_hold)
        else:
            out = self._control_step(actions)
        rewards, terminated, truncated, events, final_obs = out
        info = {"events": events, "final_obs": final_obs}
        return self.observe(), rewards, terminated, truncated, info

    def _control_step(self, actions):
        """One control step: (rewards, terminated, truncated, events, final_obs)."""
        c = self.config
        n = len(self.bots)
        acts, chosen = body_actions(self, actions)
        prev = self.positions()
        acts = np.clip(acts, -1.0, 1.0)
        cmd = self._velocities_for(prev, acts) if c.body == "disc" else acts
        plain = c.body == "disc" and self.terrain.flat
        for i, b in enumerate(self.bots):
            b.prev_pos = prev[i]
            b.contacts = 0
            if plain:
                b.control.velocity = (0.0, 0.0) if b.idle else (float(cmd[i, 0]), float(cmd[i, 1]))
        for _ in range(c.control_every):
            if not plain:  # terrain and cars act every frame
                (drive_discs if c.body == "disc" else drive_cars)(self, cmd)
            self.space.step(self.dt)
            self.frame += 1
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        events: list[dict] = []
        pending = getattr(self, "_pending_truncate", set())
        self._pending_truncate = set()
        if c.goal_mode == "follow":
            goal = self._player_goal()
            for b in self.bots:
                b.goal = goal
        now = self.positions()
        final_obs = np.zeros((n, self.observation_space.dim))
        for i, b in enumerate(self.bots):
            if b.idle:
                continue
            pos = now[i]
            if i in pending:  # the change made this goal unreachable: it moves
                b.goal_contacts += b.contacts
                rewards[i] = c.reward_collision * b.contacts
                truncated[i] = True
                final_obs[i] = self.observe([i])[0]
                events.append(self._record(i, False, (self.frame - b.goal_t0) * self.dt))
                self._new_goal(i)
                continue
            d = self._distance(b.goal, pos)
            r = (b.dist - d) / (c.max_speed * self.control_dt) - c.time_cost
            r += c.reward_collision * b.contacts
            b.goal_contacts += b.contacts
            b.dist = d
            elapsed = (self.frame - b.goal_t0) * self.dt
            if _segment_hits(b.prev_pos, pos, b.goal, c.goal_radius):
                r += c.reward_goal
                terminated[i] = True
                events.append(self._record(i, True, elapsed))
                if c.goal_mode == "follow":
                    self._respawn_player()
                self._new_goal(i)
            elif elapsed >= b.timeout:
                truncated[i] = True
                final_obs[i] = self.observe([i])[0]
                events.append(self._record(i, False, elapsed))
                self._new_goal(i)
            rewards[i] = r
        if chosen is not None and c.option_cost > 0:  # not for idle bots
            rewards -= c.option_cost * ((chosen != 0) & ~np.array([b.idle for b in self.bots]))
        return rewards, terminated, truncated, events, final_obs

    def _record(self, i: int, reached: bool, elapsed: float) -> dict:
        b = self.bots[i]
        rec = {
            "bot": i,
            "goal_id": b.goal_id,
            "start": b.goal_t0 * self.dt,
            "time": elapsed,
            "lower_bound": b.lower_bound,
            "reached": bool(reached),
            "collisions": b.goal_contacts,
        }
        self.records.append(rec)
        return rec

    def _respawn_player(self) -> None:
        p = self.sample_goal(np.array(self.player_body.position))
        self.player_body.position = tuple(p)
        self.player_body.velocity = (0.0, 0.0)
        self.space.reindex_shapes_for_body(self.player_body)
        goal = self._player_goal()
        for b in self.bots:
            b.goal = goal
            b.dist = self._distance(goal, np.array(b.body.position))

    def set_player_velocity(self, v) -> None:
        """Drive the player body (keyboard, or a scripted wanderer): world m/s, norm-clipped."""
        if self.player_body is None:
            raise ValueError("this arena has no player (config player = true)")
        v = check_array("player velocity", v, (2,))
        n = float(np.hypot(v[0], v[1]))
        if n > self.config.player_speed:
            v = v * (self.config.player_speed / n)
        self.player_control.velocity = tuple(v)

    # -- views ---------------------------------------------------------------------------
    def positions(self) -> np.ndarray:
        return np.array([b.body.position for b in self.bots], dtype=np.float64).reshape(-1, 2)

    def velocities(self) -> np.ndarray:
        return np.array([b.body.velocity for b in self.bots], dtype=np.float64).reshape(-1, 2)

    def goals(self) -> np.ndarray:
        return np.array([b.goal for b in self.bots])

    def state_dict(self) -> dict:
        """A JSON-able snapshot of what a viewer draws (layout, bots, goals, player)."""
        return {
            "config": asdict(self.config),
            "time": self.time,
            "positions": self.positions().tolist(),
            "goals": self.goals().tolist(),
        }


def _segment_hits(a, b, p, radius: float) -> bool:
    ax, ay, bx, by, px, py = float(a[0]), float(a[1]), float(b[0]), float(b[1]), p[0], p[1]
    abx, aby = bx - ax, by - ay
    L2 = abx * abx + aby * aby
    t = 0.0 if L2 < 1e-18 else min(max(((px - ax) * abx + (py - ay) * aby) / L2, 0.0), 1.0)
    return math.hypot(px - ax - t * abx, py - ay - t * aby) <= radius
