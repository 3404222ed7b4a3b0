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

from navbot.config import check, setting
from navbot.learners.case_based_anneal import WAIT as ANNEAL_WAIT
from navbot.learners.case_thinning import THIN_MODES
from navbot.learners.casebase import EVICTIONS, INDEXES
from navbot.learners.density import DEFAULT_BUDGET
from navbot.learners.policy_agreement import SAMPLE as AGREE_SAMPLE

__all__ = ["DEFAULT_PRESET", "PRESETS", "CaseBasedConfig", "with_default_preset"]

UPDATES = ("direct", "residual", "baird")
#: bounds that keep an accepted config from hanging, overflowing or exhausting memory
WIDTHS = (1e-6, 1e6)  # tau_s, delta_s, sigma_s, sigma_a, state weights
MAX_CASES = 10**9
MAX_GRID = 2048  # grid actions N; the action-kernel table U is N x N
MAX_FRBA_ITERS = 64
MAX_CACHE = 2**16  # arena elements per case
MAX_QUERY_CELLS = 2**16  # hash-grid cells one query may visit
#: learning updates after which survival_gamma decides whether the rewards are a survival reward
SURVIVAL_AFTER = 1000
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
    # (measured: docs/notes/issue-11.md; surprise is relative to the learned within-case spread)
    # Delta_s = the density rule's / case_density^(1/d): 0.02 at 2-D; epsilon waits for a
    # reward that makes Q = 0 pessimistic (CartPole's +1; never Mountain-Car's -1; issue 17)
    "planning": {"update": "direct", "normalize": "nlms", "alpha": 0.1, "case_density": 2.25,
                 "init": "interpolate", "epsilon": 0.1, "epsilon_decay": 5000,
                 "epsilon_when": "pessimistic", "replay": 30, "replay_recent": 0,
                 "memory": 4, "surprise": 3.0, "shift_min": 40, "remap": True, "shaped_gamma": 0.9,
                 # the greedy policy acts on a Polyak average of the values (issue 11, session 4)
                 "value_average": 10000.0},
}  # fmt: skip
#: what NavBrain uses when neither the brain nor the learner config names a preset
DEFAULT_PRESET = "planning"


@dataclass
class CaseBasedConfig:
    preset: str = setting("", choices=("", *PRESETS))
    """a name of PRESETS ("planning", "model-free", "paper") whose values fill the fields not
    given explicitly; "" (default): the field defaults below"""
    tau_s: float | None = setting(None, lo=WIDTHS[0], hi=WIDTHS[1])
    """activation radius tau_s (normalized state units): cases closer than this are active
    (None: the density rule's, navbot.learners.density; 0.1 for 2 inputs)"""
    delta_s: float | None = setting(None, lo=WIDTHS[0], hi=WIDTHS[1])
    """density threshold Delta_s: a case is stored when none lies within it (<= tau_s;
    None: the density rule's, 0.03 for 2 inputs)"""
    sigma_s: float | None = setting(None, lo=WIDTHS[0], hi=WIDTHS[1])
    """width of the Gaussian state kernel K^s (normalized units; None: the density rule's,
    0.05 for 2 inputs)"""
    case_budget: int = setting(DEFAULT_BUDGET, lo=1)
    """cases allowed at 50k learning steps, growing as sqrt(steps): sets the density rule's
    lengths and the budget guard (see navbot.learners.density)"""
    case_density: float = setting(1.0, lo=0.0, lo_open=True, hi=1e6)
    """when delta_s is None: Delta_s = the density rule's Delta_s / case_density^(1/d), d
    inputs (about case_density times more cases; tau_s and sigma_s keep the rule's), so a
    preset's density follows the number of inputs; the budget guard still caps the count"""
    adapt_density: bool | None = None
    """budget guard: widen tau_s, Delta_s, sigma_s when the cases outgrow the budget
    (None: on when all three lengths come from the density rule)"""
    thin: str = setting("off", choices=THIN_MODES)
    """when the budget guard widens the lengths, thin the stored cases to the new Delta_s,
    a removed case's remembered transitions going to its nearest kept case ("keep": kept
    cases keep their values; "smooth": they take the old interpolated values at their
    centres; "off": never; see navbot.learners.case_thinning)"""
    refit: bool = False
    """after every change of the geometry (learned weights, a widening), fit the case
    values so the new geometry interpolates the old values at the case centres (the
    greedy policy does not jump with the metric; see navbot.learners.case_thinning)"""
    learn_weights: bool | None = None
    """learn the state_weights from the inputs' extents and relevance to Q (None: on when
    the lengths come from the rule, state_weights is None and there are >= 3 inputs)"""
    weights_freeze: float = setting(0.0, lo=0.0, hi=1.0)
    """the learned state_weights stop changing once an update moves none of them by more
    than this (|ln(w_new / w_old)|; 0.02: 2 %): the metric stands, so it no longer flips
    greedy actions (0: they keep learning)"""
    sigma_a: float = setting(0.2, lo=WIDTHS[0], hi=WIDTHS[1])
    """width of the Gaussian action kernel K^a (normalized action units, actions in [0, 1])"""
    state_weights: list[float] | None = setting(None, lo=WIDTHS[0], hi=WIDTHS[1])
    """per-dimension weights of the squared normalized state distance (None: all 1)"""
    alpha: float = setting(0.3, lo=0.0, lo_open=True, hi=2.0)
    """step size (with normalize="nlms" the fraction of the TD error corrected per step)"""
    alpha_start: float = setting(0.0, lo=0.0, hi=2.0)
    """a larger step size while the case base is young: alpha_start up to learning step
    alpha_hold, then linearly down to alpha over alpha_ramp steps; alpha once shaped_gamma
    switches, and for the first 64 steps, so that a shaped reward is seen first and such a
    world never takes a young step (the arena's shows both signs after 2-12 steps; 0: off;
    see navbot.learners.case_based_anneal)"""
    alpha_hold: int = setting(0, lo=0, hi=10**12)
    """learning step up to which alpha_start holds before it anneals (with alpha_start > 0)"""
    alpha_ramp: int = setting(0, lo=0, hi=10**12)
    """learning steps over which alpha_start falls linearly to alpha (with alpha_start > 0)"""
    refine_at: int = setting(0, lo=0, hi=10**12)
    """learning step at which tau_s, Delta_s and sigma_s shrink by the factor refine: a
    finer case base once the values are mature (new cases fill in at the finer Delta_s;
    never in a world with a shaped reward or one above (1 - gamma) q_default, as
    alpha_start; 0: never; see navbot.learners.case_based_anneal)"""
    refine: float = setting(1.0, lo=0.0, lo_open=True, hi=1.0)
    """the factor refine_at applies to the three lengths (1: none)"""
    refine_stand: float = setting(0.0, lo=0.0, hi=1.0)
    """with refine_at: refine, from refine_at on, once the case values stand: at the first
    look (every 500 learning steps) where their mean absolute change since the last look is
    below this fraction of their mean magnitude (0: at refine_at itself)"""
    refine_fit: bool = False
    """with refine_at: at the refine, fit the case values so the finer geometry interpolates
    the values before it at the case centres (the greedy policy does not jump with the
    kernel; see navbot.learners.case_thinning)"""
    alpha_agree: int = setting(0, lo=0, hi=10**9)
    """every this many learning steps, scale the step by how much the greedy policy still
    changes on sampled visited states: alpha while alpha_flips of their greedy actions
    flip per window, down to alpha_floor x alpha as it stands (0: off; see
    navbot.learners.policy_agreement)"""
    alpha_floor: float = setting(0.1, lo=0.0, lo_open=True, hi=1.0)
    """the smallest share of alpha alpha_agree leaves"""
    alpha_flips: float = setting(0.1, lo=0.0, lo_open=True, hi=1.0)
    """the flip rate per window at or above which alpha_agree keeps the full step"""
    alpha_decay: float = setting(0.0, lo=0.0)
    """harmonic step decay alpha / (1 + t / alpha_decay), t = updates so far (0: constant;
    keep 0 for non-stationary worlds)"""
    gamma: float = setting(0.99, lo=0.0, hi=1.0)
    """discount factor"""
    update: str = setting("direct", choices=UPDATES)
    """"direct" (semi-gradient), "residual" (residual gradient, the paper's) or "baird" (mix)"""
    phi: float = setting(0.5, lo=0.0, hi=1.0)
    """Baird's residual mix coefficient, used by update="baird" (0 direct .. 1 residual)"""
    normalize: str = setting("nlms", choices=NORMALIZE)
    """step scaling: "nlms" (divide by |gradient|^2), "none", or "nlms-residual" (|direction|^2)"""
    init: str = setting("paper", choices=INITS)
    """new-case values: "paper" (R_new * Ka weights), "interpolate" (current Q) or "constant\""""
    q_init: float = 0.0
    """new-case value for init="constant\""""
    q_default: float = 0.0
    """Q where no case is active (0 is optimistic under -1 rewards)"""
    epsilon: float = setting(0.05, lo=0.0, hi=1.0)
    """probability of a uniformly random action while exploring"""
    epsilon_decay: float = setting(0.0, lo=0.0)
    """harmonic decay of epsilon: epsilon / (1 + t / epsilon_decay), t = learning updates so
    far (0: constant)"""
    epsilon_when: str = setting("always", choices=("always", "pessimistic"))
    """"always", or "pessimistic": epsilon only once a reward r > (1 - gamma) q_default has
    been seen, i.e. once Q = q_default where no case is active is no longer optimistic
    (before, the optimism explores: Mountain-Car's -1 rewards never switch it on)"""
    noise_std: float = setting(0.1, lo=0.0)
    """Gaussian exploration noise on Box actions (normalized action units; 0 = none)"""
    action_bins: int = setting(7, lo=2)
    """grid points per dimension of a Box action space"""
    frba: bool = True
    """refine the best grid action of a Box action space by golden-section search"""
    frba_iters: int = setting(12, lo=1, hi=MAX_FRBA_ITERS)
    """golden-section steps per coordinate and sweep"""
    index: str = setting("grid", choices=INDEXES)
    """spatial index: "grid" (hash grid) or "brute" (scan all cases; for tests)"""
    index_cell: float = setting(0.0, lo=0.0, hi=WIDTHS[1])
    """hash-grid cell side in units of tau_s (0: 1 up to 3-D, 2 above)"""
    max_cases: int = setting(0, lo=0, hi=MAX_CASES)
    """cap on stored cases (0: no cap)"""
    max_active: int = setting(0, lo=0, hi=MAX_CASES)
    """at most this many active cases per state, the nearest (0: every case within tau_s);
    bounds a tick's work where many cases lie within tau_s (4 or more inputs)"""
    eviction: str = setting("lru", choices=EVICTIONS)
    """what a new case does when the cap is reached: "lru" replaces the least recently
    activated case, "none" is not stored"""
    replay: int = setting(0, lo=0)
    """planning: remembered real transitions replayed per tick, the tick's planning budget
    (0: model-free, no memory; see navbot.learners.planning)"""
    replay_work: int = setting(0, lo=0)
    """planning: the tick's replays also stop once they have read this many case rows
    (both active sets of each replay, plus the cases its queries scan on an active-set
    cache miss): bounds a tick's cost where active sets are large (many inputs); 0: only
    `replay` bounds them"""
    replay_recent: int = setting(0, lo=0)
    """planning: of those, the trajectory's previous transitions, newest first"""
    replay_budget: int = setting(0, lo=0)
    """planning: every this many learning steps, set the tick's replays from the values'
    drift: `replay` while they move, down to `replay_min` as they settle (0: off, always
    `replay`; see navbot.learners.replay_budget)"""
    replay_min: int = setting(2, lo=0)
    """planning: the tick's replays once the values have settled (with replay_budget)"""
    replay_settle: float = setting(0.25, lo=1e-6, hi=1.0)
    """planning: the share of its peak below which the drift lowers the budget (with
    replay_budget)"""
    memory: int = setting(4, lo=1)
    """planning: real transitions remembered per case and grid action (newest kept)"""
    surprise: float = setting(0.0, lo=0.0)
    """planning: drop a case-action's remembered transitions whose displacement z(s') - z(s)
    differs from a new one's by more than this many times the world's typical mismatch
    within a case-action (a running RMS learned as it plays: no world's units; 0: off)"""
    surprise_reward: float = setting(0.0, lo=0.0)
    """planning: ... or whose reward differs by more than this (0: off)"""
    replay_bonus: float = setting(0.0, lo=0.0, hi=1e6)
    """planning: Dyna-Q+ optimism for actions the policy stopped taking: a replayed reward
    gains this x sqrt(transitions remembered since its case-action was last taken); 0: off"""
    value_bound: bool = False
    """every 256 updates clip the case values into the range of discounted returns,
    [min(0, r_min), max(0, r_max)] / (1 - gamma) from the rewards seen, widened by its own
    width on either side, so long play cannot drift them; off when gamma = 1 (NavBrain
    turns it on by default)"""
    memory_age: int = setting(0, lo=0)
    """planning: remembered transitions older than this many remembered transitions are
    dropped, so the actions the policy stopped taking no longer replay a world that drifted
    away (a slot still visited renews its entries long before; 0: keep them)"""
    surprise_scope: str = setting("action", choices=("action", "case"))
    """planning: a surprise drops that case-action's stale entries ("action") or every
    action's entries of the case ("case")"""
    replay_cache: int = setting(256, lo=0, hi=MAX_CACHE)
    """planning: elements (a case id and a weight, 12 bytes) per case of the arena that
    caches the replays' active sets (0: query at every replay; the values are the same
    either way, bit for bit; a replay hits when its two active sets are in the arena)"""
    shift_min: int = setting(40, lo=0)
    """planning: when this many of an action's surprises (a decaying count, at least a
    quarter of its compared transitions) agree on one displacement everywhere (a reversed
    or weaker engine), its older remembered transitions are shifted by it (0: never)"""
    remap: bool = True
    """planning: when two shifted actions now do what the other did (swapped controls),
    they swap their values"""
    since_change: bool = False
    """planning: once an action shifts (decided as without it), the shift, its remap and a
    swap's partner take the median of the surprises since the change began, not older
    unrelated ones still in the decaying statistics; a swap also swaps the value average
    (from its snapshot when the shift waited; navbot.learners.planning_change)"""
    value_average: float = setting(0.0, lo=0.0, hi=1e9)
    """time constant (learning steps) of a Polyak average of the case values that the greedy
    policy acts on (act/act_batch with explore=False, greedy_actions, q_values, explain);
    learning and exploring use the raw values; a detected change restarts it (0: off, the
    raw values; see navbot.learners.value_average)"""
    shaped_gamma: float = setting(0.0, lo=0.0, hi=1.0)
    """once the non-terminal rewards have had both signs (a shaped, progress-like reward,
    where a long horizon drowns the action gaps), gamma becomes this (0: keep gamma)"""
    survival_gamma: float = setting(0.0, lo=0.0, hi=1.0)
    """if the first SURVIVAL_AFTER (1000) learning updates saw positive non-terminal rewards
    and no negative one (a reward for staying alive, like CartPole's +1: the episode's end
    is the penalty, and a slow failure hundreds of steps ahead vanishes under gamma 0.99),
    gamma becomes this from then on (0: keep gamma; shaped_gamma wins if both signs come)"""

    def __post_init__(self) -> None:
        if self.preset != "" and self.preset not in PRESETS:
            raise ValueError(
                f'case-based preset must be one of {sorted(PRESETS)} (or ""), got {self.preset!r}'
            )
        check(self, "case-based")  # types and the bounds above
        _check_relations(self)

    def epsilon_at(self, updates: int, r_max: float) -> float:
        """epsilon after ``updates`` learning updates, ``r_max`` the largest reward seen:
        0 while epsilon_when="pessimistic" and Q = q_default is still optimistic (no reward
        above (1 - gamma) q_default yet: Mountain-Car's -1 rewards never switch it on,
        CartPole's +1 do), then epsilon / (1 + updates / epsilon_decay)."""
        if self.epsilon_when == "pessimistic" and self.q_default_optimistic(r_max):
            return 0.0
        if self.epsilon_decay > 0.0:
            return self.epsilon / (1.0 + updates / self.epsilon_decay)
        return self.epsilon

    def q_default_optimistic(self, r_max: float) -> bool:
        """True while Q = q_default is still optimistic: ``r_max``, the largest reward seen,
        is not above (1 - gamma) q_default, the reward per step that Q = q_default assumes.
        epsilon_when="pessimistic", the young step size and refine (case_based_anneal) wait
        on it."""
        return not r_max > (1.0 - self.gamma) * self.q_default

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


# -- validation beyond one field's bounds ---------------------------------------------------
def _check_relations(c: CaseBasedConfig) -> None:
    if c.tau_s is not None and c.delta_s is not None and c.delta_s > c.tau_s:
        raise ValueError(
            f"case-based delta_s (Delta_s = {c.delta_s!r}) must not exceed "
            f"tau_s = {c.tau_s!r}, or stored cases would leave states with none active"
        )
    if c.replay_recent > c.replay:
        raise ValueError(
            f"case-based replay_recent ({c.replay_recent}) must not exceed replay "
            f"({c.replay}): the recent replays are part of the tick's budget"
        )
    if c.replay_budget > 0 and c.replay_min > c.replay:
        raise ValueError(
            f"case-based replay_min ({c.replay_min}) must not exceed replay ({c.replay}): "
            "the budget falls from replay to replay_min"
        )
    if c.alpha_agree and c.alpha_agree < AGREE_SAMPLE:
        raise ValueError(
            f"case-based alpha_agree = {c.alpha_agree!r}: the window must be 0 (off) or at "
            f"least {AGREE_SAMPLE} learning steps (one sampled state per step at most)"
        )
    if c.alpha_start > 0 and c.alpha_hold + c.alpha_ramp <= ANNEAL_WAIT:
        raise ValueError(
            f"case-based alpha_start = {c.alpha_start!r} needs alpha_hold + alpha_ramp > "
            f"{ANNEAL_WAIT} (the young step begins at learning step {ANNEAL_WAIT}); use "
            "alpha_start = 0 for a constant alpha"
        )
    if (c.refine_at > 0) != (c.refine < 1.0):
        raise ValueError(
            f"case-based refine_at = {c.refine_at!r} and refine = {c.refine!r}: give both "
            "(a learning step > 0 and a factor < 1) or neither"
        )
    if (c.refine_stand > 0 or c.refine_fit) and c.refine_at <= 0:
        raise ValueError(
            f"case-based refine_stand = {c.refine_stand!r} / refine_fit = {c.refine_fit!r} "
            "need refine_at and refine (the earliest learning step and the factor)"
        )
    if c.index_cell != 0 and c.index_cell < 1e-3:  # 0: the default cell
        raise ValueError(
            f"case-based.index_cell: expected 0 or a number in [0.001, {WIDTHS[1]:g}], "
            f"got {c.index_cell!r}"
        )
    if c.state_weights is not None:
        c.state_weights = [float(x) for x in c.state_weights]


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
