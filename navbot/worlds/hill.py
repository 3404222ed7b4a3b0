"""The hill world: Mountain-Car with real rigid-body physics in pymunk.

Units are SI: metres, seconds, kilograms, newtons.

The hill
    A polyline of joined static segments (``Segment.set_neighbors``, so the wheel does not
    catch on the joints) sampling ``y = HILL_HEIGHT * sin(3 x / TRACK_SCALE)``: the
    Mountain-Car profile with one Mountain-Car unit = ``TRACK_SCALE`` = 12 m and a valley
    2 m below, a summit 2 m above the middle height. A vertical wall stands at the left edge;
    the goal flag at ``x = 6 m`` (Mountain-Car's 0.5) on the right summit.
The car
    A rolling disc (radius 0.3 m, 1000 kg, friction 1 on friction-1 ground, so it rolls
    without slipping), pulled by gravity (9.81 m/s^2) and by an engine force along its
    heading (the track tangent under it), ``push * amplitude * ENGINE_FORCE`` with push in
    [-1, 1].
Observation
    ``(x, v)``: the horizontal position of the wheel's centre in [-14.4, 6.0] m (Mountain-Car
    units times 12) and its signed speed along the track in [-V_MAX, V_MAX] m/s.
Control step
    0.1 s = ``SUBSTEPS`` (5) pymunk steps of 0.02 s. The engine force is re-aimed along the
    tangent at every sub-step (pymunk resets forces after each step). The state is read
    back after the last sub-step and clipped to the box (the speed clip acts as a governor,
    as Mountain-Car's velocity clip does). If the wheel has left the ground, the next step
    puts it back on the track at the same ``x``: the state stays ``(x, v)``.
Calibration
    ``ENGINE_FORCE`` = 0.18 m g = 1766 N, 0.4 of the pull of the steepest slope (Mountain-
    Car's 0.001 / 0.0025). Full throttle from rest in the valley reaches at most x = -3.30 m,
    far short of the goal, so the car must rock back and forth, as in Mountain-Car. The
    coasting period in the valley is 68.7 control steps (Mountain-Car: 72.5). The
    minimum-time policy (``navbot optimum hill --grid 401``, value iteration on the
    physics) takes 58.59 steps on average from the 2500 evaluation starts (Mountain-Car:
    49.2); the velocity heuristic 63.29. ``navbot bench hill`` prints these figures.
Determinism and batching
    A control step is a pure function of ``(state, action)``: the wheel is placed on the
    track at ``x`` (touching it, moving along the tangent at speed ``v``, spinning at
    ``-v / r``) and stepped. Every control step begins by parking all cars far above the
    hill and taking one contact-free pymunk step, which (with ``collision_persistence = 1``)
    drops every cached contact, so nothing carries over from earlier steps or episodes: the
    spaces are built once and reused, and a long-used world gives the same transitions as a
    brand-new one (tested; rebuilding a space is what costs time, and pymunk's
    ``space.copy()`` is not bit-exact anyway). ``batch_step`` steps many cars together in a
    few persistent spaces ("lanes": cars on a non-colliding shape filter, neighbours in
    ``x`` spread over different lanes to keep the broad phase cheap) and reads and writes
    all bodies at once with ``pymunk.batch``. Each car's arithmetic is the same as alone in
    its own space, so batched and single transitions are bit-identical (tested). Gravity is
    applied as a per-body force, so idle cars parked far above the hill stay put.
"""

from __future__ import annotations

import math

import numpy as np

from navbot.extras import require
from navbot.spaces import Box, Discrete, check_array
from navbot.worlds.car import CarWorld

pymunk = require("pymunk", "the hill world")
pb = require("pymunk.batch", "the hill world")

__all__ = ["HillWorld", "hill_height", "TRACK_SCALE", "GOAL_X"]

TRACK_SCALE = 12.0  # metres per Mountain-Car unit
HILL_HEIGHT = 2.0  # m: the profile is HILL_HEIGHT * sin(3 x / TRACK_SCALE)
CAR_RADIUS = 0.3  # m
CAR_MASS = 1000.0  # kg
GRAVITY = 9.81  # m/s^2
ENGINE_FORCE = 0.18 * CAR_MASS * GRAVITY  # N at amplitude 1
FRICTION = 1.0
CONTROL_DT = 0.1  # s per control step
SUBSTEPS = 5
X_MIN = -1.2 * TRACK_SCALE  # m: the wheel's centre touches the wall here
GOAL_X = 0.5 * TRACK_SCALE  # m
V_MAX = 7.0  # m/s
SEGMENT_LENGTH = 0.1  # m (horizontal) per static segment
WALL_X = X_MIN - CAR_RADIUS
TRACK_LEFT = WALL_X - 0.5
TRACK_RIGHT = 0.75 * TRACK_SCALE
PARK_Y = 1000.0  # m: idle cars wait up here, 1 m apart
LANE_CARS = 100  # cars per lane: more lanes cost Python, fuller ones a busier broad phase


def hill_height(x):
    """Height of the ground at horizontal position ``x`` (m)."""
    return HILL_HEIGHT * np.sin(3.0 * np.asarray(x, dtype=np.float64) / TRACK_SCALE)


def _slope(x):
    return 3.0 * HILL_HEIGHT / TRACK_SCALE * np.cos(3.0 * np.asarray(x) / TRACK_SCALE)


class _CentrePath:
    """Where the wheel's centre runs: the hill offset by the radius along its normal."""

    def __init__(self, n: int = 8001):
        xi = np.linspace(TRACK_LEFT - 1.0, TRACK_RIGHT + 1.0, n)
        s = _slope(xi)
        norm = np.sqrt(1.0 + s * s)
        self.cx = xi - CAR_RADIUS * s / norm
        self.cy = hill_height(xi) + CAR_RADIUS / norm
        self.tx = 1.0 / norm
        self.ty = s / norm

    def height(self, x: np.ndarray) -> np.ndarray:
        return np.interp(x, self.cx, self.cy)

    def tangent(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tx = np.interp(x, self.cx, self.tx)
        ty = np.interp(x, self.cx, self.ty)
        n = np.sqrt(tx * tx + ty * ty)
        return tx / n, ty / n

    def tangent1(self, x: float) -> tuple[float, float]:
        """:meth:`tangent` for one float, with the same arithmetic (so the same bits)."""
        tx = float(np.interp(x, self.cx, self.tx))
        ty = float(np.interp(x, self.cx, self.ty))
        n = math.sqrt(tx * tx + ty * ty)
        return tx / n, ty / n


PATH = _CentrePath()

_FIELDS = (
    pb.BodyFields.ANGLE
    | pb.BodyFields.POSITION
    | pb.BodyFields.VELOCITY
    | pb.BodyFields.ANGULAR_VELOCITY
)
_LAYOUT = pb.get_body_layout(_FIELDS)
_PV = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
_PV_LAYOUT = pb.get_body_layout(_PV)


def build_hill_space() -> pymunk.Space:
    """A fresh space holding the hill and the wall (no car)."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)  # gravity is a per-body force: parked cars must not fall
    space.collision_slop = 0.001  # pymunk's default 0.1 is for pixels, not metres
    space.collision_persistence = 1  # one contact-free step forgets every cached contact
    xs = np.linspace(TRACK_LEFT, TRACK_RIGHT, int((TRACK_RIGHT - TRACK_LEFT) / SEGMENT_LENGTH) + 1)
    pts = [(float(x), float(y)) for x, y in zip(xs, hill_height(xs))]
    terrain = pymunk.ShapeFilter(categories=0b01)
    shapes = []
    for i in range(len(pts) - 1):
        seg = pymunk.Segment(space.static_body, pts[i], pts[i + 1], 0.0)
        seg.set_neighbors(pts[max(i - 1, 0)], pts[min(i + 2, len(pts) - 1)])
        seg.friction = FRICTION
        seg.elasticity = 0.0
        seg.filter = terrain
        shapes.append(seg)
    y_wall = float(hill_height(WALL_X))
    wall = pymunk.Segment(space.static_body, (WALL_X, y_wall - 1.0), (WALL_X, y_wall + 6.0), 0.0)
    wall.friction = 0.0
    wall.elasticity = 0.0  # inelastic, as Mountain-Car's wall
    wall.filter = terrain
    space.add(*shapes, wall)
    return space


def add_cars(space: pymunk.Space, count: int, first_park: int = 0) -> list[pymunk.Body]:
    """Add ``count`` wheels, parked 1 m apart at ``PARK_Y``; they never touch each other."""
    moment = pymunk.moment_for_circle(CAR_MASS, 0.0, CAR_RADIUS)
    car_filter = pymunk.ShapeFilter(categories=0b10, mask=0b01)
    bodies = []
    for k in range(first_park, first_park + count):
        body = pymunk.Body(CAR_MASS, moment)
        body.position = (float(k), PARK_Y)
        wheel = pymunk.Circle(body, CAR_RADIUS)
        wheel.friction = FRICTION
        wheel.elasticity = 0.0
        wheel.filter = car_filter
        space.add(body, wheel)
        bodies.append(body)
    return bodies


def _set_bodies(space: pymunk.Space, fields, records: np.ndarray) -> None:
    buf = pb.Buffer()
    buf.set_float_buf(np.ascontiguousarray(records, dtype=np.float64).reshape(-1))
    pb.set_space_bodies(space, fields, buf)


def _get_bodies(space: pymunk.Space, fields, stride: int) -> np.ndarray:
    buf = pb.Buffer()
    pb.get_space_bodies(space, fields, buf)
    return np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, stride).copy()


class _Lane:
    """One persistent space whose cars are stepped together; grows on demand."""

    def __init__(self, capacity: int):
        self.space = build_hill_space()
        self.bodies: list[pymunk.Body] = []
        self.dt = CONTROL_DT / SUBSTEPS
        self.grow(capacity)

    @property
    def capacity(self) -> int:
        return len(self.bodies)

    def grow(self, capacity: int) -> None:
        if capacity > self.capacity:
            self.bodies += add_cars(self.space, capacity - self.capacity, self.capacity)
        buf = pb.Buffer()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, buf)
        native_ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        where = {int(i): k for k, i in enumerate(native_ids)}
        # Record k of a batch buffer goes to the k-th body in pymunk's iteration order, which
        # also visits the static body: its record must hold its true (zero) state.
        self.n_records = len(native_ids)
        self.slot = np.array([where[b.id] for b in self.bodies], dtype=np.int64)
        self.parked = np.zeros((self.n_records, _LAYOUT.float_stride))
        pos = _LAYOUT[pb.BodyFields.POSITION][0]
        self.parked[self.slot, pos] = np.arange(self.capacity, dtype=np.float64)
        self.parked[self.slot, pos + 1] = PARK_Y
        self.no_force = np.zeros((self.n_records, 2))

    def run(self, x: np.ndarray, v: np.ndarray, force: np.ndarray, substeps: int):
        """One control step for ``len(x) <= capacity`` cars; returns raw ``(x', v', y')``."""
        slot = self.slot[: len(x)]
        pos = _LAYOUT[pb.BodyFields.POSITION][0]
        vel = _LAYOUT[pb.BodyFields.VELOCITY][0]
        ang_v = _LAYOUT[pb.BodyFields.ANGULAR_VELOCITY][0]
        # Park every car and take one contact-free step: no contact survives into this step.
        _set_bodies(self.space, _FIELDS, self.parked)
        _set_bodies(self.space, pb.BodyFields.FORCE, self.no_force)
        self.space.step(self.dt)
        rec = self.parked.copy()
        tx, ty = PATH.tangent(x)
        rec[slot, pos] = x
        rec[slot, pos + 1] = PATH.height(x)
        rec[slot, vel] = v * tx
        rec[slot, vel + 1] = v * ty
        rec[slot, ang_v] = -v / CAR_RADIUS  # rolling without slipping
        _set_bodies(self.space, _FIELDS, rec)
        forces = np.zeros((self.n_records, 2))
        p_off = _PV_LAYOUT[pb.BodyFields.POSITION][0]
        v_off = _PV_LAYOUT[pb.BodyFields.VELOCITY][0]
        stride = _PV_LAYOUT.float_stride
        cx = x
        for _ in range(substeps):
            forces[slot, 0] = force * tx
            forces[slot, 1] = force * ty - CAR_MASS * GRAVITY
            _set_bodies(self.space, pb.BodyFields.FORCE, forces)
            self.space.step(self.dt)
            pv = _get_bodies(self.space, _PV, stride)[slot]
            cx = pv[:, p_off]
            tx, ty = PATH.tangent(cx)  # re-aim the engine along the heading
        v2 = pv[:, v_off] * tx + pv[:, v_off + 1] * ty
        return cx, v2, pv[:, p_off + 1]

    def run_one(self, x: float, v: float, force: float, substeps: int) -> tuple[float, float]:
        """:meth:`run` for one car through pymunk's attributes: the same operations on the
        same numbers (hence the same bits), without the batch buffers' overhead."""
        body = self.bodies[0]
        body.angle = 0.0
        body.position = (0.0, PARK_Y)
        body.velocity = (0.0, 0.0)
        body.angular_velocity = 0.0
        body.force = (0.0, 0.0)
        self.space.step(self.dt)
        tx, ty = PATH.tangent1(x)
        body.position = (x, float(np.interp(x, PATH.cx, PATH.cy)))
        body.velocity = (v * tx, v * ty)
        body.angular_velocity = -v / CAR_RADIUS
        weight = CAR_MASS * GRAVITY
        cx = x
        for _ in range(substeps):
            body.force = (force * tx, force * ty - weight)
            self.space.step(self.dt)
            cx = body.position.x
            tx, ty = PATH.tangent1(cx)
        vx, vy = body.velocity
        return cx, vx * tx + vy * ty


class HillWorld(CarWorld):
    """Mountain-Car on a pymunk hill; the interface of :class:`navbot.worlds.MountainCar`."""

    name = "hill"
    x_min, goal_x, v_max = X_MIN, GOAL_X, V_MAX
    observation_space = Box(np.array([X_MIN, -V_MAX]), np.array([GOAL_X, V_MAX]), ("x", "v"))
    metadata = {"render_fps": 10}

    def __init__(
        self,
        continuous: bool = False,
        amplitude: float = 1.0,
        max_episode_steps: int = 200,
        substeps: int = SUBSTEPS,
    ):
        if not isinstance(max_episode_steps, int) or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps}")
        if not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.continuous = bool(continuous)
        self.action_space: Box | Discrete = (
            Box(np.array([-1.0]), np.array([1.0]), ("push",))
            if continuous
            else Discrete(3, (-1.0, 0.0, 1.0))
        )
        self.amplitude = float(check_array("amplitude", amplitude, ()))
        self.max_episode_steps = max_episode_steps
        self.substeps = substeps
        self.np_random = np.random.default_rng()
        self.state = np.zeros(2)
        self.last_push = 0.0
        self.wheel_angle = 0.0  # drawing only: the state does not need it
        self.policy = None  # a batch policy the view can draw as an inset
        self.info_lines: list[str] = []
        self._elapsed = 0
        self._lanes: list[_Lane] = []
        self._single: _Lane | None = None  # one car alone: step() and batches of one
        self.view = None  # attached by the caller (attach_view); the world never builds one

    # -- the physics, vectorized ------------------------------------------------------
    def pushes(self, actions) -> np.ndarray:
        """Engine pushes in [-1, 1] for a batch of actions (indices or continuous values)."""
        if self.continuous:
            a = check_array("actions", actions).reshape(-1)
            return np.clip(a, -1.0, 1.0)
        a = np.asarray(actions).reshape(-1)
        if not np.issubdtype(a.dtype, np.integer):
            if not np.all(np.isfinite(a.astype(np.float64))) or np.any(a != np.round(a)):
                raise ValueError(f"discrete actions must be integers in [0, 3), got {a[:8]}")
        a = a.astype(np.int64)
        if np.any((a < 0) | (a > 2)):
            raise ValueError(
                f"discrete actions must be integers in [0, 3), got {a[(a < 0) | (a > 2)][:8]}"
            )
        return a - 1.0

    def _lane(self, k: int, capacity: int) -> _Lane:
        while len(self._lanes) <= k:
            self._lanes.append(_Lane(LANE_CARS))
        lane = self._lanes[k]
        if lane.capacity < capacity:
            # A lane's results do not depend on its capacity (tested), so grow in place.
            lane.grow(max(capacity, 2 * lane.capacity))
        return lane

    def batch_step(self, states, actions) -> tuple[np.ndarray, np.ndarray]:
        """Advance many states one control step: returns ``(next_states, terminated)``."""
        states = self.observation_space.check_batch("states", states)
        box = self.observation_space
        if np.any(states < box.low) or np.any(states > box.high):
            bad = states[np.any((states < box.low) | (states > box.high), axis=1)][0]
            raise ValueError(
                f"state {bad.tolist()} lies outside the box {box.low.tolist()} .. "
                f"{box.high.tolist()}"
            )
        push = self.pushes(actions)
        n = len(states)
        if len(push) != n:
            raise ValueError(f"got {len(push)} actions for {n} states")
        return self._transition(states, push * self.amplitude * ENGINE_FORCE)

    def _transition(self, states: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(states)
        x2 = np.empty(n)
        v2 = np.empty(n)
        if n == 1:
            if self._single is None:
                self._single = _Lane(1)
            x2[0], v2[0] = self._single.run_one(
                float(states[0, 0]), float(states[0, 1]), float(force[0]), self.substeps
            )
            n = 0
        # Neighbours in x go to different lanes: overlapping bounding boxes cost time.
        k_lanes = -(-n // LANE_CARS) if n else 0
        order = np.argsort(states[:, 0], kind="stable")
        for k in range(k_lanes):
            idx = order[k::k_lanes]
            lane = self._lane(k, len(idx))
            x2[idx], v2[idx], _ = lane.run(
                states[idx, 0], states[idx, 1], force[idx], self.substeps
            )
        x2 = np.clip(x2, X_MIN, GOAL_X)
        v2 = np.clip(v2, -V_MAX, V_MAX)
        return np.stack([x2, v2], axis=1), x2 >= GOAL_X

    def optimum_key(self) -> dict:
        """The physics constants, for the optimum cache key (a recalibration is a new key)."""
        return {
            "physics": [
                TRACK_SCALE,
                HILL_HEIGHT,
                CAR_RADIUS,
                CAR_MASS,
                GRAVITY,
                ENGINE_FORCE,
                FRICTION,
                CONTROL_DT,
                self.substeps,
                V_MAX,
                SEGMENT_LENGTH,
            ]
        }

    # -- the Gymnasium-shaped interface ----------------------------------------------
    def _after_reset(self) -> None:
        self.last_push = 0.0
        self.wheel_angle = 0.0
        self._draw_live()

    def step(self, action):
        action = self.check_action(action)
        push = float(np.clip(action[0], -1.0, 1.0)) if self.continuous else action - 1.0
        nxt, term = self._transition(
            self.state[None, :], np.array([push * self.amplitude * ENGINE_FORCE])
        )
        self.last_push = push
        self.wheel_angle -= 0.5 * (self.state[1] + nxt[0, 1]) * CONTROL_DT / CAR_RADIUS
        self.state = nxt[0]
        self._elapsed += 1
        terminated = bool(term[0])
        truncated = (not terminated) and self._elapsed >= self.max_episode_steps
        self._draw_live()
        return self.state.copy(), -1.0, terminated, truncated, {"amplitude": self.amplitude}

    # -- drawing: a view (navbot.render.hill_view.HillView) is attached by the caller ----
    def attach_view(self, view) -> None:
        """Draw through ``view`` (anything with ``draw(world)`` and ``close()``); a view in
        "human" mode is drawn after every reset and step."""
        self.view = view

    def _draw_live(self) -> None:
        if self.view is not None and getattr(self.view, "render_mode", None) == "human":
            self.view.draw(self)

    def render(self):
        """Draw the current state through the attached view (a frame or None); None
        without a view."""
        return None if self.view is None else self.view.draw(self)

    def close(self) -> None:
        if self.view is not None:
            self.view.close()
            self.view = None
