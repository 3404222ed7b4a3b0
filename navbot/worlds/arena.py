"""The navigation arena: top-down pymunk bots that chase goals which keep changing.

Physics
    A pymunk space with zero gravity, rebuilt by every ``reset``. Each bot is a dynamic disc
    tied to a kinematic control body by a PivotJoint and a GearJoint with ``max_bias = 0``
    (pymunk's ``examples/tank.py``): the joints only cancel the velocity difference, with a
    bounded force, so setting the control body's velocity is a desired-velocity command, the
    force bound is the bot's acceleration limit and a zero command is ground friction.
Action
    A 2-D desired velocity in ``[-1, 1]^2`` (times ``max_speed``, norm clipped to it),
    expressed in the bot frame (below). A holonomic disc has no heading to turn, so
    thrust-and-turn would add a heading state dimension and a turning problem the learner
    would have to solve first; a desired velocity keeps both the state and the action small.
Bot frame and perception (8 dims by default, all in a box)
    The frame's x axis points at the goal (at the route-hint waypoint when ``route_hint``),
    y to its left. A disc has no heading, so this goal-aligned frame is the only
    egocentric frame; it makes the goal direction the constant +x (free invariance: the
    open-space policy is one constant action) and removes one input. Inputs: goal distance
    ``min(d / distance_scale, 1)``; own velocity ``(v_x, v_y) / max_speed`` in the frame;
    ``n_rays`` range sensors (``space.segment_query_first``) at angles spread over
    ``ray_spread_deg`` around +x, each ``clearance / ray_range`` clipped to [0, 1]. Why 8:
    1 + 2 are the least a goal seeker needs; 5 rays (front, two at +-40 deg, two at +-80)
    are the fewest that see a pillar ahead and a wall alongside, and the case base's size
    grows with every input.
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
    (``(shortest-path length - goal_radius) / max_speed``) and moves: ``truncated``. With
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
from dataclasses import asdict, dataclass, field

import numpy as np
import pymunk

from navbot.planning.astar import FieldSolver, Grid, path_length, smooth_path
from navbot.spaces import Box, check_array
from navbot.worlds.arena_layouts import clearance, get_layout

__all__ = ["Arena", "ArenaConfig"]

WALL_TYPE, BOT_TYPE = 1, 2
CAT_WALL, CAT_BOT, CAT_PLAYER = 0b001, 0b010, 0b100
_NEIGH = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


@dataclass
class ArenaConfig:
    layout: str | dict = "pillars"
    """layout name (open, pillars, rooms) or a layout dict (see arena_layouts)"""
    n_bots: int = 1
    """number of bots in the arena"""
    physics_hz: int = 60
    """physics frames per simulated second"""
    control_every: int = 4
    """physics frames per control step (decision); 4 at 60 Hz is 15 decisions a second"""
    bot_radius: float = 0.3
    """bot disc radius (m)"""
    max_speed: float = 3.0
    """bot top speed (m/s)"""
    max_accel: float = 12.0
    """bot acceleration limit (m/s^2): the joints' force bound divided by the mass"""
    n_rays: int = 5
    """number of range sensors"""
    ray_spread_deg: float = 160.0
    """angle covered by the rays, centred on the frame's +x"""
    ray_range: float = 3.0
    """sensor range beyond the bot's rim (m)"""
    distance_scale: float = 4.0
    """goal distances at or beyond this read 1 (m)"""
    goal_radius: float = 0.5
    """a goal is reached when the bot centre comes this close (m)"""
    goal_min_dist: float = 4.0
    """random goals appear at least this far from the bot (m)"""
    timeout_factor: float = 3.0
    """a goal moves after this many times its lower bound"""
    goal_mode: str = "random"
    """random: a new random goal on reach/timeout; follow: goals track the player"""
    route_hint: bool = False
    """align the frame with the next waypoint of the grid route instead of the goal"""
    hint_lookahead: int = 4
    """how many grid cells ahead along the route the hint waypoint lies"""
    progress: str = "geodesic"
    """progress measure for the reward: geodesic (grid distance field) or euclidean"""
    time_cost: float = 0.0
    """reward subtracted every control step (0: see the module notes on why)"""
    reward_goal: float = 1.0
    """reward on reaching a goal"""
    reward_collision: float = -1.0
    """reward per new wall contact"""
    bot_collisions: bool = False
    """bots collide with one another (off: a team shares the arena without blocking)"""
    player: bool = False
    """add a player body (a moving target for goal_mode = follow)"""
    player_speed: float = 2.0
    """the player's top speed (m/s)"""
    grid_res: float = 0.25
    """planning-grid cell size (m)"""
    plan_margin: float = 0.05
    """extra inflation of the planning grid beyond the bot radius (m)"""
    spawn: list | None = None
    """bot start positions [[x, y], ...]; None samples free positions"""

    def __post_init__(self) -> None:
        def pos_int(name, v):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"arena {name} must be an integer >= 1, got {v!r}")

        for name in ("n_bots", "physics_hz", "control_every", "n_rays", "hint_lookahead"):
            pos_int(name, getattr(self, name))
        for name in (
            "bot_radius",
            "max_speed",
            "max_accel",
            "ray_range",
            "distance_scale",
            "goal_radius",
            "timeout_factor",
            "player_speed",
            "grid_res",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < v < math.inf):
                raise ValueError(f"arena {name} must be a finite number > 0, got {v!r}")
        for name in ("goal_min_dist", "plan_margin", "time_cost", "ray_spread_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 <= v < math.inf):
                raise ValueError(f"arena {name} must be a finite number >= 0, got {v!r}")
        for name in ("reward_goal", "reward_collision"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"arena {name} must be a finite number, got {v!r}")
        if self.goal_mode not in ("random", "follow"):
            raise ValueError(
                f"arena goal_mode must be 'random' or 'follow', got {self.goal_mode!r}"
            )
        if self.goal_mode == "follow" and not self.player:
            raise ValueError("arena goal_mode 'follow' needs player = true")
        if self.progress not in ("geodesic", "euclidean"):
            raise ValueError(
                f"arena progress must be 'geodesic' or 'euclidean', got {self.progress!r}"
            )
        if self.ray_spread_deg > 360:
            raise ValueError(f"arena ray_spread_deg must be <= 360, got {self.ray_spread_deg}")


@dataclass
class _Bot:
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


class Arena:
    """``n_bots`` bots in one pymunk space; ``step`` takes one action per bot."""

    name = "arena"

    def __init__(self, config: ArenaConfig | dict | None = None, seed: int = 0, **kwargs):
        if isinstance(config, dict) or config is None:
            from navbot.learners.base import config_from_dict

            config = config_from_dict(ArenaConfig, {**(config or {}), **kwargs}, "arena config")
        elif kwargs:
            raise ValueError(f"pass either an ArenaConfig or keyword options, not both: {kwargs}")
        self.config = c = config
        self._layout0 = get_layout(c.layout)
        self.layout = self._layout0
        self.width, self.height = self.layout["size"]
        d = 3 + c.n_rays
        names = ("goal_dist", "v_x", "v_y") + tuple(f"ray{k}" for k in range(c.n_rays))
        low = np.array([0.0, -1.0, -1.0] + [0.0] * c.n_rays)
        self.observation_space = Box(low, np.ones(d), names)
        self.action_space = Box(-np.ones(2), np.ones(2), ("v_x", "v_y"))
        half = math.radians(c.ray_spread_deg) / 2
        self.ray_angles = np.linspace(-half, half, c.n_rays) if c.n_rays > 1 else np.zeros(1)
        self.dt = 1.0 / c.physics_hz
        self.control_dt = c.control_every * self.dt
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
        self.records: list[dict] = []
        self.changes: list[dict] = []
        self._static: dict[str, list] = {}
        self._fields: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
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
        self.bots: list[_Bot] = []
        self._shape_bot: dict[pymunk.Shape, int] = {}
        for i, p in enumerate(spawns):
            self.bots.append(self._make_bot(i, p))
        for i in range(c.n_bots):
            self._new_goal(i)
        return self.observe()

    def _box_shape(self, rect) -> pymunk.Poly:
        x0, y0, x1, y1 = rect
        verts = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        return pymunk.Poly(self.space.static_body, verts)

    def _circle_shape(self, item) -> pymunk.Circle:
        return pymunk.Circle(self.space.static_body, item["radius"], tuple(item["center"]))

    def _add_static(self, name: str, shapes: list) -> None:
        for s in self._static.pop(name, []):
            self.space.remove(s)
        for s in shapes:
            s.collision_type = WALL_TYPE
            s.filter = pymunk.ShapeFilter(categories=CAT_WALL)
            s.friction = 0.0
            s.elasticity = 0.0
            self.space.add(s)
        self._static[name] = shapes

    def _control_pair(self, body: pymunk.Body, accel: float) -> pymunk.Body:
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0  # velocity correction only: friction, not a spring
        pivot.max_force = body.mass * accel
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = body.moment * 10.0
        self.space.add(control, pivot, gear)
        return control

    def _make_bot(self, i: int, pos) -> _Bot:
        c = self.config
        body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, c.bot_radius))
        body.position = tuple(pos)
        shape = pymunk.Circle(body, c.bot_radius)
        shape.collision_type = BOT_TYPE
        mask = CAT_WALL | CAT_PLAYER | (CAT_BOT if c.bot_collisions else 0)
        shape.filter = pymunk.ShapeFilter(categories=CAT_BOT, mask=mask)
        shape.friction = 0.0
        shape.elasticity = 0.0
        self.space.add(body, shape)
        control = self._control_pair(body, c.max_accel)
        self._shape_bot[shape] = i
        return _Bot(body, shape, control, np.array(pos, dtype=np.float64), prev_pos=np.array(pos))

    def _make_player(self) -> pymunk.Body:
        c = self.config
        body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, c.bot_radius))
        body.position = tuple(self._sample_free(c.bot_radius + 0.2))
        shape = pymunk.Circle(body, c.bot_radius)
        shape.filter = pymunk.ShapeFilter(categories=CAT_PLAYER, mask=CAT_WALL | CAT_BOT)
        shape.friction = 0.0
        self.space.add(body, shape)
        self._player_control = self._control_pair(body, 2 * c.max_accel)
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

    # -- planning grid --------------------------------------------------------------------
    def _rebuild_grid(self) -> None:
        c = self.config
        res = c.grid_res
        cols, rows = int(round(self.width / res)), int(round(self.height / res))
        xs = (np.arange(cols) + 0.5) * res
        ys = (np.arange(rows) + 0.5) * res
        X, Y = np.meshgrid(xs, ys)
        cl = clearance(self.layout, np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(rows, cols)
        self.grid = Grid.from_clearance(cl, c.bot_radius + c.plan_margin, res)
        self._solver = FieldSolver(self.grid)
        self._labels = _components(self.grid.blocked)
        self._fields.clear()

    def _free_cell_near(self, xy) -> tuple[int, int]:
        """The bot's cell, or the nearest free one when it is pressed against a wall."""
        r, c = self.grid.cell_of(xy)
        if not self.grid.blocked[r, c]:
            return r, c
        rows, cols = self.grid.shape
        for rad in range(1, 6):
            best = None
            for dr in range(-rad, rad + 1):
                for dc in range(-rad, rad + 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < rows and 0 <= cc < cols and not self.grid.blocked[rr, cc]:
                        d = dr * dr + dc * dc
                        if best is None or d < best[0]:
                            best = (d, (rr, cc))
            if best is not None:
                return best[1]
        return r, c

    def _field(self, goal_xy) -> tuple[np.ndarray, np.ndarray]:
        """(distance in m, hint waypoint flat index) for the goal's cell, cached."""
        cell = self.grid.cell_of(goal_xy)
        hit = self._fields.get(cell)
        if hit is not None:
            return hit
        dist = self._solver.field(cell) * self.grid.res
        rows, cols = dist.shape
        pad = np.pad(dist, 1, constant_values=np.inf)
        flat = np.arange(rows * cols).reshape(rows, cols)
        best = dist.copy()
        parent = flat.copy()
        for dr, dc in _NEIGH:
            nb = pad[1 + dr : 1 + dr + rows, 1 + dc : 1 + dc + cols]
            better = nb < best - 1e-12
            best = np.where(better, nb, best)
            idx = np.clip(flat + dr * cols + dc, 0, rows * cols - 1)
            parent = np.where(better, idx, parent)
        step = parent.ravel()
        hint = step.copy()
        for _ in range(self.config.hint_lookahead - 1):
            hint = step[hint]
        if len(self._fields) > 4096:
            self._fields.clear()
        self._fields[cell] = (dist, hint)
        return dist, hint

    def geodesic(self, goal_xy, xy) -> float:
        """Distance field value at ``xy`` for a goal at ``goal_xy``, bilinear between cells."""
        dist, _ = self._field(goal_xy)
        res = self.grid.res
        u = float(xy[0]) / res - 0.5
        v = float(xy[1]) / res - 0.5
        c0, r0 = int(math.floor(u)), int(math.floor(v))
        fu, fv = u - c0, v - r0
        rows, cols = dist.shape
        tot = wsum = 0.0
        for dr, dc, w in ((0, 0, (1 - fu) * (1 - fv)), (0, 1, fu * (1 - fv))):
            tot, wsum = _acc(dist, r0 + dr, c0 + dc, w, tot, wsum)
        for dr, dc, w in ((1, 0, (1 - fu) * fv), (1, 1, fu * fv)):
            tot, wsum = _acc(dist, r0 + dr, c0 + dc, w, tot, wsum)
        if wsum <= 1e-9:
            cell = self._free_cell_near(xy)
            d = dist[cell]
            return float(d + np.linalg.norm(self.grid.centre(cell) - np.asarray(xy)))
        return tot / wsum

    def shortest_path(self, start_xy, goal_xy) -> list[np.ndarray] | None:
        """A taut shortest route (world points) from the field's descent, or None."""
        dist, _ = self._field(goal_xy)
        cell = self._free_cell_near(start_xy)
        if not math.isfinite(dist[cell]):
            return None
        goal_cell = self.grid.cell_of(goal_xy)
        cells = [cell]
        rows, cols = dist.shape
        while cell != goal_cell and len(cells) < rows * cols:
            r, c = cell
            nxt = min(
                (
                    (dist[r + dr, c + dc], (r + dr, c + dc))
                    for dr, dc in _NEIGH
                    if 0 <= r + dr < rows and 0 <= c + dc < cols
                ),
                key=lambda t: t[0],
            )
            cell = nxt[1]
            cells.append(cell)
        pts = [np.asarray(start_xy, dtype=np.float64)]
        pts += [self.grid.centre(cc) for cc in cells[1:-1]]
        pts.append(np.asarray(goal_xy, dtype=np.float64))
        return smooth_path(self.grid, pts)

    def lower_bound(self, start_xy, goal_xy) -> float:
        """``(shortest-path length - goal_radius) / max_speed`` in seconds (inf: unreachable)."""
        path = self.shortest_path(start_xy, goal_xy)
        if path is None:
            return math.inf
        c = self.config
        return max(path_length(path) - c.goal_radius, 0.0) / c.max_speed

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

    # -- changes mid-run -----------------------------------------------------------------
    def set_door(self, name: str, open_: bool) -> None:
        """Open or close the door ``name``; the planning grid follows."""
        door = self._item("doors", name)
        door["open"] = bool(open_)
        self._add_static(name, [] if door["open"] else [self._box_shape(door["rect"])])
        self._after_change({"kind": "door", "name": name, "open": door["open"]})

    def move_obstacle(self, name: str, center) -> None:
        """Move pillar ``name`` (a circle) or box ``name`` so that its centre is ``center``."""
        p = check_array("obstacle centre", center, (2,))
        for key in ("circles", "boxes"):
            for item in self.layout[key]:
                if item["name"] != name:
                    continue
                if key == "circles":
                    r = item["radius"]
                    if not (r <= p[0] <= self.width - r and r <= p[1] <= self.height - r):
                        raise ValueError(f"pillar {name!r} at {p.tolist()} leaves the arena")
                    item["center"] = p.tolist()
                    shapes = [self._circle_shape(item)]
                else:
                    x0, y0, x1, y1 = item["rect"]
                    hw, hh = (x1 - x0) / 2, (y1 - y0) / 2
                    if not (hw <= p[0] <= self.width - hw and hh <= p[1] <= self.height - hh):
                        raise ValueError(f"box {name!r} at {p.tolist()} leaves the arena")
                    item["rect"] = [p[0] - hw, p[1] - hh, p[0] + hw, p[1] + hh]
                    shapes = [self._box_shape(item["rect"])]
                self._add_static(name, shapes)
                self._after_change({"kind": "move", "name": name, "center": p.tolist()})
                return
        raise ValueError(f"no obstacle named {name!r}; known: {self._names('circles', 'boxes')}")

    def toggle(self, name: str) -> None:
        """Demos' key: flip a door, or remove/restore any other obstacle."""
        if any(d["name"] == name for d in self.layout["doors"]):
            self.set_door(name, not self._item("doors", name)["open"])
            return
        for key in ("circles", "boxes"):
            for item in self.layout[key]:
                if item["name"] == name:
                    hidden = item.get("hidden", False)
                    item["hidden"] = not hidden
                    if item["hidden"]:
                        self._add_static(name, [])
                    elif key == "circles":
                        self._add_static(name, [self._circle_shape(item)])
                    else:
                        self._add_static(name, [self._box_shape(item["rect"])])
                    self._after_change({"kind": "toggle", "name": name})
                    return
        raise ValueError(f"no obstacle or door named {name!r}")

    def _item(self, key: str, name: str) -> dict:
        for item in self.layout[key]:
            if item["name"] == name:
                return item
        raise ValueError(f"no {key[:-1]} named {name!r}; known: {self._names(key)}")

    def _names(self, *keys) -> list[str]:
        return [it["name"] for k in keys for it in self.layout[k]]

    def _after_change(self, event: dict) -> None:
        self._rebuild_grid()
        self.changes.append({**event, "time": self.time})
        self._pending_truncate = set()
        for i, b in enumerate(self.bots):
            if b.idle or not math.isfinite(b.timeout):
                continue
            cell = self.grid.cell_of(b.goal)
            start = self._free_cell_near(np.array(b.body.position))
            if self.grid.blocked[cell] or self._labels[cell] != self._labels[start]:
                self._pending_truncate.add(i)
            else:
                b.dist = self._distance(b.goal, np.array(b.body.position))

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
        """The bot frame's unit axes (x toward the goal or hint waypoint, y to its left)."""
        b = self.bots[i]
        pos = np.array(b.body.position)
        target = b.goal
        if self.config.route_hint and not b.idle:
            target = self.hint_point(i)
        d = target - pos
        n = float(np.hypot(d[0], d[1]))
        ex = d / n if n > 1e-9 else np.array([1.0, 0.0])
        return ex, np.array([-ex[1], ex[0]])

    def hint_point(self, i: int) -> np.ndarray:
        """The route-hint waypoint: ``hint_lookahead`` cells ahead on the grid route."""
        b = self.bots[i]
        pos = np.array(b.body.position)
        if self.grid.blocked[self.grid.cell_of(b.goal)]:
            return b.goal  # a change just covered the goal; it moves on the next step
        dist, hint = self._field(b.goal)
        cell = self._free_cell_near(pos)
        if not math.isfinite(dist[cell]):
            return b.goal
        rows, cols = dist.shape
        w = int(hint[cell[0] * cols + cell[1]])
        wr, wc = divmod(w, cols)
        if (wr, wc) == self.grid.cell_of(b.goal):
            return b.goal
        return self.grid.centre((wr, wc))

    def _velocities_for(self, pos: np.ndarray, acts: np.ndarray) -> np.ndarray:
        ex, ey = _basis(self._targets(range(len(self.bots))) - pos)
        v = (acts[:, :1] * ex + acts[:, 1:] * ey) * self.config.max_speed
        n = np.hypot(v[:, 0], v[:, 1])
        scale = np.where(n > self.config.max_speed, self.config.max_speed / np.maximum(n, 1e-12), 1)
        return v * scale[:, None]

    def action_to_velocity(self, i: int, action) -> np.ndarray:
        """World-frame desired velocity (m/s) for bot ``i``'s action."""
        ex, ey = self.frame_basis(i)
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        v = (a[0] * ex + a[1] * ey) * self.config.max_speed
        n = float(np.hypot(v[0], v[1]))
        if n > self.config.max_speed:
            v *= self.config.max_speed / n
        return v

    def velocity_to_action(self, i: int, v_world) -> np.ndarray:
        """The action that asks bot ``i`` for world velocity ``v_world`` (the inverse map)."""
        ex, ey = self.frame_basis(i)
        v = np.asarray(v_world, dtype=np.float64) / self.config.max_speed
        return np.clip(np.array([v @ ex, v @ ey]), -1.0, 1.0)

    def _targets(self, idx: list[int]) -> np.ndarray:
        hint = self.config.route_hint
        return np.array(
            [
                self.bots[i].goal if (not hint or self.bots[i].idle) else self.hint_point(i)
                for i in idx
            ]
        ).reshape(-1, 2)

    def observe(self, idx: list[int] | None = None) -> np.ndarray:
        """Observations of all bots (or of bots ``idx``), shape ``(n, 3 + n_rays)``."""
        c = self.config
        idx = list(range(len(self.bots))) if idx is None else list(idx)
        bots = [self.bots[i] for i in idx]
        pos = np.array([b.body.position for b in bots], dtype=np.float64).reshape(-1, 2)
        vel = np.array([b.body.velocity for b in bots], dtype=np.float64).reshape(-1, 2)
        goals = np.array([b.goal for b in bots]).reshape(-1, 2)
        ex, ey = _basis(self._targets(idx) - pos)
        out = np.empty((len(idx), 3 + c.n_rays))
        out[:, 0] = np.minimum(np.hypot(*(goals - pos).T) / c.distance_scale, 1.0)
        out[:, 1] = np.clip(np.sum(vel * ex, axis=1) / c.max_speed, -1.0, 1.0)
        out[:, 2] = np.clip(np.sum(vel * ey, axis=1) / c.max_speed, -1.0, 1.0)
        out[:, 3:] = self._rays_batch(pos, ex)
        return out

    def _rays_batch(self, pos: np.ndarray, ex: np.ndarray) -> np.ndarray:
        c = self.config
        reach = c.bot_radius + c.ray_range
        ca, sa = np.cos(self.ray_angles), np.sin(self.ray_angles)
        ends_x = pos[:, :1] + reach * (ex[:, :1] * ca - ex[:, 1:] * sa)
        ends_y = pos[:, 1:] + reach * (ex[:, :1] * sa + ex[:, 1:] * ca)
        alpha = np.ones(ends_x.shape)
        query = self.space.segment_query_first
        flt = self._ray_filter
        for i, (px, py) in enumerate(pos.tolist()):
            exs, eys = ends_x[i].tolist(), ends_y[i].tolist()
            for k in range(len(exs)):
                hit = query((px, py), (exs[k], eys[k]), 0.0, flt)
                if hit is not None:
                    alpha[i, k] = hit.alpha
        return np.clip((alpha * reach - c.bot_radius) / c.ray_range, 0.0, 1.0)

    def rays(self, pos, ex) -> np.ndarray:
        """Range readings in [0, 1] for rays at ``ray_angles`` around unit direction ``ex``."""
        p = check_array("ray origin", pos, (2,))
        e = check_array("ray direction", ex, (2,))
        return self._rays_batch(p[None], e[None] / max(float(np.hypot(*e)), 1e-12))[0]

    def step(self, actions):
        """One control step for every bot.

        ``actions``: shape ``(n_bots, 2)`` in the action box (clipped). Returns
        ``(obs, rewards, terminated, truncated, info)``; ``terminated[i]``: bot ``i`` reached
        its goal (a new one is in ``obs[i]``); ``truncated[i]``: its goal timed out and moved,
        or the layout change made it unreachable. ``info["events"]`` lists finished goals;
        ``info["final_obs"][i]`` is bot ``i``'s observation of its old goal when truncated.
        """
        c = self.config
        n = len(self.bots)
        acts = check_array("actions", actions)
        if acts.shape != (n, 2):
            raise ValueError(f"actions must have shape ({n}, 2), got {acts.shape}")
        prev = self.positions()
        cmd = self._velocities_for(prev, np.clip(acts, -1.0, 1.0))
        for i, b in enumerate(self.bots):
            b.prev_pos = prev[i]
            b.contacts = 0
            b.control.velocity = (0.0, 0.0) if b.idle else (float(cmd[i, 0]), float(cmd[i, 1]))
        for _ in range(c.control_every):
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
        final_obs = np.zeros((n, 3 + c.n_rays))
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
        info = {"events": events, "final_obs": final_obs}
        return self.observe(), rewards, terminated, truncated, info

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


def _basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit x axes along rows of ``d`` (+x where ``d`` is zero) and their left normals."""
    n = np.hypot(d[:, 0], d[:, 1])
    ok = n > 1e-9
    ex = np.where(ok[:, None], d / np.where(ok, n, 1.0)[:, None], [1.0, 0.0])
    return ex, np.stack([-ex[:, 1], ex[:, 0]], axis=1)


def _acc(dist, r, c, w, tot, wsum):
    rows, cols = dist.shape
    if 0 <= r < rows and 0 <= c < cols and math.isfinite(dist[r, c]) and w > 0:
        return tot + w * dist[r, c], wsum + w
    return tot, wsum


def _segment_hits(a, b, p, radius: float) -> bool:
    ax, ay, bx, by, px, py = float(a[0]), float(a[1]), float(b[0]), float(b[1]), p[0], p[1]
    abx, aby = bx - ax, by - ay
    L2 = abx * abx + aby * aby
    t = 0.0 if L2 < 1e-18 else min(max(((px - ax) * abx + (py - ay) * aby) / L2, 0.0), 1.0)
    return math.hypot(px - ax - t * abx, py - ay - t * aby) <= radius


def _components(blocked: np.ndarray) -> np.ndarray:
    """Connected components (8-connected, no corner cutting) of the free cells; -1 blocked."""
    rows, cols = blocked.shape
    lab = np.full(blocked.shape, -1, dtype=np.int64)
    k = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if blocked[r0, c0] or lab[r0, c0] >= 0:
                continue
            stack = [(r0, c0)]
            lab[r0, c0] = k
            while stack:
                r, c = stack.pop()
                for dr, dc in _NEIGH:
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < rows and 0 <= cc < cols) or blocked[rr, cc]:
                        continue
                    if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                        continue
                    if lab[rr, cc] < 0:
                        lab[rr, cc] = k
                        stack.append((rr, cc))
            k += 1
    return lab
