"""The arena's configuration: one dataclass, every field a one-line doc, checked on build."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from navbot.worlds.arena.options import DEFAULT_OPTIONS, OPTIONS

__all__ = ["ArenaConfig", "EXTRA_CHANNELS"]

EXTRA_CHANNELS = {
    "grip": 1,
    "slope": 2,
    "ahead": 1,
    "current": 2,
    "turn": 1,
    "waypoint": 1,
    "stop": 1,
    "position": 2,
    "goal": 2,
}
MAX_HOLD = 100  # option_hold's bound: one held step is this many control steps at most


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
    hint_sight: float = 0.0
    """> 0: the hint waypoint is instead the farthest route cell within this many metres
    that the bot's cell sees (a straight segment clear of the inflated grid: the taut
    route), never nearer than hint_lookahead cells; 0: off"""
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
    steep_cost: float = 0.0
    """> 0: planning-grid cells where the ground's push exceeds the grip cost 1 + this times
    their length in the route (distance field, hints, A*), and no taut route cuts across
    them; 0: the route is geometric (obstacles only)"""
    spawn: list | None = None
    """bot start positions [[x, y], ...]; None samples free positions"""
    body: str = "disc"
    """disc: holonomic, action = desired velocity; car: heading, action = (throttle, steer)"""
    control: str = "direct"
    """direct: the action is the body's command; options: a Discrete choice among the
    hand-written local options of ``options.OPTIONS`` (option 0 chases the waypoint)"""
    options: list = field(default_factory=lambda: list(DEFAULT_OPTIONS))
    """options: the ones the learner chooses among (names of ``options.OPTIONS``), the
    first the default an unseen state takes (default: the first six, without arrive)"""
    option_cost: float = 0.0
    """options: reward subtracted for each control step whose option is not option 0 (a
    deliberation cost: deviate from chasing only where the learned gain pays for it; with
    ``option_hold`` k, k times per held decision)"""
    option_hold: int = 1
    """options: each chosen option is held for this many control steps (the learner decides
    once per hold; the option's rule and the shield still act every control step)"""
    shield: bool = False
    """options, discs: a hand-written safety layer overrides the chosen option where the bot
    could no longer stop short of the wall its velocity sweeps into (see ``options``)"""
    shield_margin: float = 0.05
    """shield: the distance (m) it keeps in hand beyond the stopping distance"""
    extra_obs: list = field(default_factory=list)
    """extra inputs: grip, slope (2: ground push), ahead (rise 1 m ahead), current (2), turn,
    position (2: the bot's world x, y on [-1, 1]), goal (2: the goal's, likewise), waypoint
    (its distance), stop (the waypoint's distance minus the stopping distance at the grip)"""
    speed_scale: float = 0.0
    """the speed (m/s) the velocity inputs read as 1 (0: max_speed; a surface whose top
    speed exceeds it needs more, or its fast states all read 1)"""
    car_engine: float = 6.0
    """car: engine acceleration at full throttle (m/s^2)"""
    car_brake: float = 12.0
    """car: braking deceleration at full reverse throttle while rolling forward (m/s^2)"""
    car_turn_rate: float = 3.0
    """car: turn rate at full steer (rad/s), reached from turn_speed up"""
    car_turn_speed: float = 1.0
    """car: below this speed (m/s) the turn rate falls in proportion (no turning on the spot)"""
    car_reverse: float = 1.0
    """car: top reverse speed (m/s)"""
    car_rolling: float = 1.0
    """car: rolling deceleration with zero throttle (m/s^2)"""

    def __post_init__(self) -> None:
        if self.body not in ("disc", "car"):
            raise ValueError(f"arena body must be 'disc' or 'car', got {self.body!r}")
        if self.control not in ("direct", "options"):
            raise ValueError(f"arena control must be 'direct' or 'options', got {self.control!r}")
        if self.control == "options" and not self.route_hint:
            raise ValueError("arena control 'options' needs route_hint = true (its waypoint)")
        if (
            not isinstance(self.options, list | tuple)
            or not self.options
            or not all(o in OPTIONS for o in self.options)
            or len(set(self.options)) != len(self.options)
        ):
            raise ValueError(
                f"arena options must be a list of distinct names of {list(OPTIONS)}, "
                f"got {self.options!r}"
            )
        self.options = list(self.options)
        if not isinstance(self.shield, bool):
            raise ValueError(f"arena shield must be true or false, got {self.shield!r}")
        if self.shield and (self.control != "options" or self.body != "disc"):
            raise ValueError(
                "arena shield needs control = 'options' and body = 'disc' (it guards a disc's "
                f"options), got control {self.control!r}, body {self.body!r}"
            )
        if not isinstance(self.extra_obs, list | tuple) or not all(
            ch in EXTRA_CHANNELS for ch in self.extra_obs
        ):
            raise ValueError(
                f"arena extra_obs must be a list of {list(EXTRA_CHANNELS)}, got {self.extra_obs!r}"
            )
        if len(set(self.extra_obs)) != len(self.extra_obs):
            raise ValueError(f"arena extra_obs lists a channel twice: {self.extra_obs}")
        self.extra_obs = list(self.extra_obs)
        self._check_numbers()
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
        if self.option_hold > 1 and self.control != "options":
            raise ValueError(
                f"arena option_hold {self.option_hold} needs control = 'options' (it holds a "
                f"chosen option), got control {self.control!r}"
            )
        if self.option_hold > MAX_HOLD:
            raise ValueError(
                f"arena option_hold must be <= {MAX_HOLD} control steps, got {self.option_hold}"
            )

    def _check_numbers(self) -> None:
        """The integer, positive, non-negative and finite fields."""
        ints = ("n_bots", "physics_hz", "control_every", "n_rays", "hint_lookahead", "option_hold")
        for name in ints:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"arena {name} must be an integer >= 1, got {v!r}")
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
            "car_engine",
            "car_brake",
            "car_turn_rate",
            "car_turn_speed",
            "car_reverse",
            "car_rolling",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < v < math.inf):
                raise ValueError(f"arena {name} must be a finite number > 0, got {v!r}")
        nonneg = ("goal_min_dist", "plan_margin", "time_cost", "ray_spread_deg", "hint_sight",
                  "shield_margin", "speed_scale", "steep_cost")  # fmt: skip
        for name in (*nonneg, "option_cost"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 <= v < math.inf):
                raise ValueError(f"arena {name} must be a finite number >= 0, got {v!r}")
        for name in ("reward_goal", "reward_collision"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"arena {name} must be a finite number, got {v!r}")
