"""The case-based learner's config: ``CaseBasedConfig`` and its presets.

``CaseBasedConfig(preset="planning" | "model-free" | "paper")`` fills the fields the caller
does not give from ``PRESETS``; ``with_default_preset`` is how NavBrain resolves a learner
config into one (``DEFAULT_PRESET`` for an empty config). The learner is
``navbot.learners.case_based``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from navbot.learners.casebase import EVICTIONS, INDEXES
from navbot.learners.density import DEFAULT_BUDGET

__all__ = ["DEFAULT_PRESET", "PRESETS", "CaseBasedConfig", "with_default_preset"]

UPDATES = ("direct", "residual", "baird")
#: bounds that keep an accepted config from hanging, overflowing or exhausting memory
WIDTHS = (1e-6, 1e6)  # tau_s, delta_s, sigma_s, sigma_a, state weights
MAX_CASES = 10**9
MAX_GRID = 2048  # grid actions N; the action-kernel table U is N x N
MAX_FRBA_ITERS = 64
MAX_CACHE = 2**16  # arena elements per case
MAX_QUERY_CELLS = 2**16  # hash-grid cells one query may visit
NORMALIZE = ("nlms", "none", "nlms-residual")
INITS = ("paper", "interpolate", "constant")


#: named configurations; a preset fills every field the caller does not give
PRESETS: dict[str, dict] = {
    # the paper's model as written: residual-gradient Q-learning, q_new = R_new * Ka weights
    "paper": {"update": "residual", "normalize": "none", "alpha": 0.3, "init": "paper",
              "epsilon": 0.05, "replay": 0},
    # the best model-free configuration (issue 3): semi-gradient NLMS, interpolated init
    "model-free": {"update": "direct", "normalize": "nlms", "alpha": 0.3,
                   "init": "interpolate", "epsilon": 0.0, "replay": 0},
    # model-free + planning: replay of real transitions per case and action (issue 11)
    # (measured: docs/notes/issue-11.md; surprise is in normalized state units per step)
    "planning": {"update": "direct", "normalize": "nlms", "alpha": 0.1, "delta_s": 0.02,
                 "init": "interpolate", "epsilon": 0.0, "replay": 30, "replay_recent": 0,
                 "memory": 4, "surprise": 0.007},
}  # fmt: skip
#: what NavBrain uses when neither the brain nor the learner config names a preset
DEFAULT_PRESET = "planning"


@dataclass
class CaseBasedConfig:
    preset: str = ""
    """a name of PRESETS ("planning", "model-free", "paper") whose values fill the fields not
    given explicitly; "" (default): the field defaults below"""
    tau_s: float | None = None
    """activation radius tau_s (normalized state units): cases closer than this are active
    (None: the density rule's, navbot.learners.density; 0.1 for 2 inputs)"""
    delta_s: float | None = None
    """density threshold Delta_s: a case is stored when none lies within it (<= tau_s;
    None: the density rule's, 0.03 for 2 inputs)"""
    sigma_s: float | None = None
    """width of the Gaussian state kernel K^s (normalized units; None: the density rule's,
    0.05 for 2 inputs)"""
    case_budget: int = DEFAULT_BUDGET
    """cases allowed at 50k learning steps, growing as sqrt(steps): sets the density rule's
    lengths and the budget guard (see navbot.learners.density)"""
    adapt_density: bool | None = None
    """budget guard: widen tau_s, Delta_s, sigma_s when the cases outgrow the budget
    (None: on when all three lengths come from the density rule)"""
    learn_weights: bool | None = None
    """learn the state_weights from the inputs' extents and relevance to Q (None: on when
    the lengths come from the rule, state_weights is None and there are >= 3 inputs)"""
    sigma_a: float = 0.2
    """width of the Gaussian action kernel K^a (normalized action units, actions in [0, 1])"""
    state_weights: list[float] | None = None
    """per-dimension weights of the squared normalized state distance (None: all 1)"""
    alpha: float = 0.3
    """step size (with normalize="nlms" the fraction of the TD error corrected per step)"""
    alpha_decay: float = 0.0
    """harmonic step decay alpha / (1 + t / alpha_decay), t = updates so far (0: constant;
    keep 0 for non-stationary worlds)"""
    gamma: float = 0.99
    """discount factor"""
    update: str = "direct"
    """"direct" (semi-gradient), "residual" (residual gradient, the paper's) or "baird" (mix)"""
    phi: float = 0.5
    """Baird's residual mix coefficient, used by update="baird" (0 direct .. 1 residual)"""
    normalize: str = "nlms"
    """step scaling: "nlms" (divide by |gradient|^2), "none", or "nlms-residual" (|direction|^2)"""
    init: str = "paper"
    """new-case values: "paper" (R_new * Ka weights), "interpolate" (current Q) or "constant\""""
    q_init: float = 0.0
    """new-case value for init="constant\""""
    q_default: float = 0.0
    """Q where no case is active (0 is optimistic under -1 rewards)"""
    epsilon: float = 0.05
    """probability of a uniformly random action while exploring"""
    noise_std: float = 0.1
    """Gaussian exploration noise on Box actions (normalized action units; 0 = none)"""
    action_bins: int = 7
    """grid points per dimension of a Box action space"""
    frba: bool = True
    """refine the best grid action of a Box action space by golden-section search"""
    frba_iters: int = 12
    """golden-section steps per coordinate and sweep"""
    index: str = "grid"
    """spatial index: "grid" (hash grid) or "brute" (scan all cases; for tests)"""
    index_cell: float = 0.0
    """hash-grid cell side in units of tau_s (0: 1 up to 3-D, 2 above)"""
    max_cases: int = 0
    """cap on stored cases (0: no cap)"""
    eviction: str = "lru"
    """what a new case does when the cap is reached: "lru" replaces the least recently
    activated case, "none" is not stored"""
    replay: int = 0
    """planning: remembered real transitions replayed per tick, the tick's planning budget
    (0: model-free, no memory; see navbot.learners.planning)"""
    replay_recent: int = 0
    """planning: of those, the trajectory's previous transitions, newest first"""
    memory: int = 4
    """planning: real transitions remembered per case and grid action (newest kept)"""
    surprise: float = 0.0
    """planning: drop a case-action's remembered transitions whose displacement z(s') - z(s)
    differs from a new one's by more than this (normalized state units; 0: off)"""
    surprise_reward: float = 0.0
    """planning: ... or whose reward differs by more than this (0: off)"""
    value_bound: bool = False
    """every 256 updates clip the case values into the range of discounted returns,
    [min(0, r_min), max(0, r_max)] / (1 - gamma) from the rewards seen, widened by its own
    width on either side, so long play cannot drift them; off when gamma = 1 (NavBrain
    turns it on by default)"""
    surprise_scope: str = "action"
    """planning: a surprise drops that case-action's stale entries ("action") or every
    action's entries of the case ("case")"""
    replay_cache: int = 128
    """planning: elements (a case id and a weight, 12 bytes) per case of the arena that
    caches the replays' active sets (0: query at every replay; the values are the same
    either way, bit for bit; a replay hits when its two active sets are in the arena)"""

    def __post_init__(self) -> None:
        if self.preset != "" and self.preset not in PRESETS:
            raise ValueError(
                f'case-based preset must be one of {sorted(PRESETS)} (or ""), got {self.preset!r}'
            )
        _check_numbers(self)
        _check_choices(self)
        _check_state_weights(self)
        _check_bounds(self)

    def check_sizes(self, dim: int, n_grid: int) -> None:
        """Refuse sizes that would make one query visit too many index cells, or the action
        grid too large (its kernel table is ``n_grid^2`` floats)."""
        if n_grid > MAX_GRID:
            raise ValueError(
                f"case-based action grid has {n_grid} actions, more than {MAX_GRID}; use fewer "
                "actions or a smaller action_bins"
            )
        if self.index == "grid":
            f = self.index_cell if self.index_cell > 0 else (1.0 if dim <= 3 else 2.0)
            per_dim = math.ceil(2.0 / f) + 1  # cells a query box spans per dimension, at most
            if per_dim**dim > MAX_QUERY_CELLS:
                raise ValueError(
                    f"case-based index_cell = {self.index_cell!r} over {dim} state dimensions "
                    f"lets one query visit up to {per_dim}^{dim} hash-grid cells (limit "
                    f"{MAX_QUERY_CELLS}); use a larger index_cell, or index='brute'"
                )


# -- validation (CaseBasedConfig.__post_init__, in steps) ------------------------------
def _num(c: CaseBasedConfig, name, lo=None, hi=None, lo_open=True, hi_open=False) -> None:
    v = getattr(c, name)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"case-based {name} must be a finite number, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"case-based {name} must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None and (v >= hi if hi_open else v > hi):
        raise ValueError(f"case-based {name} must be {'<' if hi_open else '<='} {hi}, got {v!r}")


def _check_numbers(c: CaseBasedConfig) -> None:
    """The lengths and the real-valued fields."""
    for name in ("tau_s", "delta_s", "sigma_s"):
        if getattr(c, name) is not None:
            _num(c, name, 0)
    if c.tau_s is not None and c.delta_s is not None and c.delta_s > c.tau_s:
        raise ValueError(
            f"case-based delta_s (Delta_s = {c.delta_s!r}) must not exceed "
            f"tau_s = {c.tau_s!r}, or stored cases would leave states with none active"
        )
    _num(c, "sigma_a", 0)
    _num(c, "alpha", 0, 2)
    _num(c, "alpha_decay", 0, lo_open=False)
    _num(c, "gamma", 0, 1, lo_open=False)
    _num(c, "phi", 0, 1, lo_open=False)
    _num(c, "q_init")
    _num(c, "q_default")
    _num(c, "epsilon", 0, 1, lo_open=False)
    _num(c, "noise_std", 0, lo_open=False)
    _num(c, "index_cell", 0, lo_open=False)
    _num(c, "surprise", 0, lo_open=False)
    _num(c, "surprise_reward", 0, lo_open=False)


def _check_choices(c: CaseBasedConfig) -> None:
    """The named choices, the flags and the integer fields."""
    for name in ("adapt_density", "learn_weights"):
        if not (getattr(c, name) is None or isinstance(getattr(c, name), bool)):
            raise ValueError(
                f"case-based {name} must be true, false or null, got {getattr(c, name)!r}"
            )
    for name, allowed in (
        ("update", UPDATES),
        ("normalize", NORMALIZE),
        ("init", INITS),
        ("index", INDEXES),
        ("eviction", EVICTIONS),
        ("surprise_scope", ("action", "case")),
    ):
        if getattr(c, name) not in allowed:
            raise ValueError(
                f"case-based {name} must be one of {allowed}, got {getattr(c, name)!r}"
            )
    for name, lo in (
        ("action_bins", 2),
        ("frba_iters", 1),
        ("max_cases", 0),
        ("replay", 0),
        ("replay_recent", 0),
        ("memory", 1),
        ("case_budget", 1),
        ("replay_cache", 0),
    ):
        v = getattr(c, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"case-based {name} must be an integer >= {lo}, got {v!r}")
    if c.replay_recent > c.replay:
        raise ValueError(
            f"case-based replay_recent ({c.replay_recent}) must not exceed replay "
            f"({c.replay}): the recent replays are part of the tick's budget"
        )
    for name in ("value_bound", "frba"):
        if not isinstance(getattr(c, name), bool):
            raise ValueError(f"case-based {name} must be true or false, got {getattr(c, name)!r}")


def _check_state_weights(c: CaseBasedConfig) -> None:
    w = c.state_weights
    if w is None:
        return
    if not isinstance(w, list | tuple) or not all(
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0
        for x in w
    ):
        raise ValueError(f"case-based state_weights must be positive numbers, got {w!r}")
    c.state_weights = [float(x) for x in w]


def _check_bounds(c: CaseBasedConfig) -> None:
    """The bounds that keep an accepted config from hanging or exhausting memory."""
    lo, hi = WIDTHS
    for name in ("tau_s", "delta_s", "sigma_s", "sigma_a"):
        if getattr(c, name) is not None:  # None: the density rule's
            _num(c, name, lo, hi, lo_open=False)
    if c.index_cell != 0:
        _num(c, "index_cell", 1e-3, hi, lo_open=False)
    w = c.state_weights
    if w is not None and not all(lo <= x <= hi for x in w):
        raise ValueError(f"case-based state_weights must lie in [{lo}, {hi}], got {w!r}")
    for name, top in (("max_cases", MAX_CASES), ("frba_iters", MAX_FRBA_ITERS),
                      ("replay_cache", MAX_CACHE)):  # fmt: skip
        if getattr(c, name) > top:
            raise ValueError(f"case-based {name} must be <= {top}, got {getattr(c, name)!r}")


_FIELDS = tuple(f.name for f in dataclasses.fields(CaseBasedConfig))
_dataclass_init = CaseBasedConfig.__init__


def _preset_init(self, *args, **kwargs):
    """The dataclass __init__, with the preset's values for the fields not given."""
    preset = args[0] if args else kwargs.get("preset", "")
    if isinstance(preset, str) and preset in PRESETS:
        given = set(_FIELDS[: len(args)]) | set(kwargs)
        for key, value in PRESETS[preset].items():
            if key not in given:
                kwargs[key] = value
    _dataclass_init(self, *args, **kwargs)


CaseBasedConfig.__init__ = _preset_init
CaseBasedConfig.PRESETS = PRESETS


def with_default_preset(config: dict, preset: str | None = None) -> dict:
    """``config`` with a ``"preset"`` key, as NavBrain resolves it.

    ``preset`` (the brain's) if given; else the config's own; else DEFAULT_PRESET for an
    empty config (nothing configured: the measured default) and "" for a non-empty one
    (its fields over the field defaults, as before presets existed).
    """
    d = dict(config)
    if preset is not None and d.get("preset", preset) != preset:
        raise ValueError(
            f"preset {preset!r} contradicts the learner config's preset {d['preset']!r}"
        )
    if "preset" not in d:
        d["preset"] = preset if preset is not None else ("" if d else DEFAULT_PRESET)
    return d


CaseBasedConfig.with_default_preset = staticmethod(with_default_preset)
