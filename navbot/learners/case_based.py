"""The paper's case-based learner (Gourdin & Sigaud, section 3), for any bounded state box.

Q is interpolated from the active cases by eq. 5 with rho = 1:
``Q(s, a) = sum_i w_i(s) sum_j u_j(a) q_ij`` with ``w_i`` the normalized state-kernel
weights of the cases within ``tau_s`` of ``s`` and ``u_j`` the normalized action-kernel
weights of the grid actions ``a_j`` (see ``navbot.learners.casebase``).

Learning (one transition ``s, a, r, s'``)
    1. If no case lies within ``Delta_s`` of ``s``, store one at ``s``. ``init="paper"``:
       ``q_new,j = R_new * u_j(a)`` with ``R_new = r``, the reward of the transition that
       created the case (the paper's rule); ``"interpolate"``: ``q_new,j`` = the current
       state-interpolated value ``sum_i w_i q_ij`` (paper rule where no case is active);
       ``"constant"``: ``q_init``.
    2. ``delta = r + gamma * max_b Q(s', b) - Q(s, a)`` (no bootstrap when terminal; where
       no case is active ``Q = q_default``).
    3. ``dq_ij = alpha * delta * (w_i(s) u_j(a) - phi * gamma * w_i(s') u_j(b)) / norm``,
       with ``phi = 0`` (``update="direct"``, semi-gradient), ``phi = 1``
       (``"residual"``, Baird's residual gradient, the paper's) or the config's ``phi``
       (``"baird"``, Baird's residual mix). ``norm`` is 1 (``normalize="none"``), the
       squared gradient norm ``sum_i w_i^2 sum_j u_j^2`` (``"nlms"``), or the squared norm
       of the update direction ``|g - phi gamma g'|^2`` floored at ``1e-3 |g|^2``
       (``"nlms-residual"``: the TD error then shrinks by the factor ``1 - alpha`` at once).

Actions
    Discrete: the grid is the actions themselves; their kernel coordinates are
    ``Discrete.values`` (else the indices), range-normalized to [0, 1]; the greedy action is
    the argmax of Q over the grid. Box (1-D or 2-D; more works, the grid grows as
    ``action_bins^k``): a uniform grid of ``action_bins`` points per dimension, then fast
    retrieval of the best action (FRBA): ``Q(s, .)`` is a normalized Gaussian-RBF function
    of the action, so after the grid argmax a coordinate-wise golden-section search inside
    one grid spacing of the best point refines it (one sweep in 1-D, two above, ``frba_iters``
    steps each,
    N kernel terms per step), kept only if it beats the grid point. The same retrieval
    gives ``b`` in the bootstrap.

Kernels
    Three numba kernels do the work, each in one call: ``_learn_step`` (one transition),
    ``_tick`` (the fused tick: one transition, then the greedy action at s' from the
    same query of s', which serves both the bootstrap max and the next action) and
    ``_greedy_batch``. They take named bundles: the case base's ``CaseArrays`` struct and
    ``CaseParams`` (``navbot.learners.casebase``), the action grid's ``ActionArrays``
    struct and ``ActionParams``, and the update rule's ``LearnParams``.

Exploration: with probability ``epsilon`` a uniformly random action (a grid index, or a
point of the box); otherwise the greedy one, plus Gaussian noise of ``noise_std`` (in
normalized action units, clipped to the box) for Box actions. All draws come from the
learner's seeded generator.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.experimental import structref

from navbot.learners.base import Learner, rng_from_state_array, rng_state_array
from navbot.learners.casebase import (
    EVICTIONS,
    INDEXES,
    CaseBase,
    _action_weights,
    _argmax,
    _best_action,
    _qbar,
    _query,
    _store,
    _to_z,
    _weights,
    make_bundle,
)
from navbot.learners.density import DEFAULT_BUDGET, DensityController, density_for
from navbot.learners.entry_point import EntryPoint
from navbot.learners.planning import (
    PlanParams,
    TransitionMemory,
    _nearest,
    _rand_below,
    _remember,
)
from navbot.spaces import Box, Discrete, check_array

__all__ = [
    "DEFAULT_PRESET",
    "PRESETS",
    "ActionArrays",
    "ActionParams",
    "CaseBasedConfig",
    "CaseBasedLearner",
    "LearnParams",
    "with_default_preset",
]

UPDATES = ("direct", "residual", "baird")
BOUND_EVERY = 256  # updates between two clips of the case values (value_bound)
#: bounds that keep an accepted config from hanging, overflowing or exhausting memory
WIDTHS = (1e-6, 1e6)  # tau_s, delta_s, sigma_s, sigma_a, state weights
MAX_CASES = 10**9
MAX_GRID = 2048  # grid actions N; the action-kernel table U is N x N
MAX_FRBA_ITERS = 64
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

    def __post_init__(self) -> None:
        if self.preset != "" and self.preset not in PRESETS:
            raise ValueError(
                f'case-based preset must be one of {sorted(PRESETS)} (or ""), got {self.preset!r}'
            )

        def num(name, lo=None, hi=None, lo_open=True, hi_open=False):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"case-based {name} must be a finite number, got {v!r}")
            if lo is not None and (v <= lo if lo_open else v < lo):
                raise ValueError(f"case-based {name} must be {'>' if lo_open else '>='} {lo}, "
                                 f"got {v!r}")  # fmt: skip
            if hi is not None and (v >= hi if hi_open else v > hi):
                raise ValueError(f"case-based {name} must be {'<' if hi_open else '<='} {hi}, "
                                 f"got {v!r}")  # fmt: skip

        for name in ("tau_s", "delta_s", "sigma_s"):
            if getattr(self, name) is not None:
                num(name, 0)
        if self.tau_s is not None and self.delta_s is not None and self.delta_s > self.tau_s:
            raise ValueError(
                f"case-based delta_s (Delta_s = {self.delta_s!r}) must not exceed "
                f"tau_s = {self.tau_s!r}, or stored cases would leave states with none active"
            )
        for name in ("adapt_density", "learn_weights"):
            if not (getattr(self, name) is None or isinstance(getattr(self, name), bool)):
                raise ValueError(
                    f"case-based {name} must be true, false or null, got {getattr(self, name)!r}"
                )
        num("sigma_a", 0)
        num("alpha", 0, 2)
        num("alpha_decay", 0, lo_open=False)
        num("gamma", 0, 1, lo_open=False)
        num("phi", 0, 1, lo_open=False)
        num("q_init")
        num("q_default")
        num("epsilon", 0, 1, lo_open=False)
        num("noise_std", 0, lo_open=False)
        num("index_cell", 0, lo_open=False)
        num("surprise", 0, lo_open=False)
        num("surprise_reward", 0, lo_open=False)
        for name, allowed in (
            ("update", UPDATES),
            ("normalize", NORMALIZE),
            ("init", INITS),
            ("index", INDEXES),
            ("eviction", EVICTIONS),
            ("surprise_scope", ("action", "case")),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"case-based {name} must be one of {allowed}, got {getattr(self, name)!r}"
                )
        for name, lo in (
            ("action_bins", 2),
            ("frba_iters", 1),
            ("max_cases", 0),
            ("replay", 0),
            ("replay_recent", 0),
            ("memory", 1),
            ("case_budget", 1),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"case-based {name} must be an integer >= {lo}, got {v!r}")
        if self.replay_recent > self.replay:
            raise ValueError(
                f"case-based replay_recent ({self.replay_recent}) must not exceed replay "
                f"({self.replay}): the recent replays are part of the tick's budget"
            )
        if not isinstance(self.value_bound, bool):
            raise ValueError(
                f"case-based value_bound must be true or false, got {self.value_bound!r}"
            )
        if not isinstance(self.frba, bool):
            raise ValueError(f"case-based frba must be true or false, got {self.frba!r}")
        if self.state_weights is not None:
            w = self.state_weights
            if not isinstance(w, list | tuple) or not all(
                isinstance(x, int | float)
                and not isinstance(x, bool)
                and math.isfinite(x)
                and x > 0
                for x in w
            ):
                raise ValueError(f"case-based state_weights must be positive numbers, got {w!r}")
            self.state_weights = [float(x) for x in w]
        lo, hi = WIDTHS
        for name in ("tau_s", "delta_s", "sigma_s", "sigma_a"):
            if getattr(self, name) is not None:  # None: the density rule's
                num(name, lo, hi, lo_open=False)
        if self.index_cell != 0:
            num("index_cell", 1e-3, hi, lo_open=False)
        if self.state_weights is not None and not all(lo <= x <= hi for x in self.state_weights):
            raise ValueError(f"case-based state_weights must lie in [{lo}, {hi}], got {w!r}")
        for name, top in (("max_cases", MAX_CASES), ("frba_iters", MAX_FRBA_ITERS)):
            if getattr(self, name) > top:
                raise ValueError(f"case-based {name} must be <= {top}, got {getattr(self, name)!r}")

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


# -- the kernels' argument bundles ----------------------------------------------------
class ActionParams(NamedTuple):
    """The action grid's constants as the kernels see them."""

    inv2a2: float
    """1 / (2 sigma_a^2), the action kernel's exponent factor"""
    refine: bool
    """refine the best grid action by golden-section search (FRBA; Box actions)"""
    iters: int
    """golden-section steps per coordinate and sweep"""


class LearnParams(NamedTuple):
    """The update rule's constants as the kernels see them."""

    alpha: float
    """step size"""
    gamma: float
    """discount factor"""
    phi: float
    """residual mix: 0 direct, 1 residual gradient"""
    q_default: float
    """Q where no case is active"""
    q_init: float
    """new-case value for init "constant\""""
    alpha_decay: float
    """harmonic step decay (0: none)"""
    init: int
    """index into INITS: 0 paper, 1 interpolate, 2 constant"""
    normalize: int
    """index into NORMALIZE_CODES: 0 none, 1 nlms, 2 nlms-residual"""


@structref.register
class ActionArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ActionArrays(structref.StructRefProxy):
    """The action grid in one numba struct: ``grid`` (N, k) normalized grid actions,
    ``U`` (N, N) action-kernel weights ``U[a, j] = u_j(a_a)``, ``spacing`` (k,) grid
    spacing, ``buf`` (7, max(N, k)) scratch rows: u, u', qbar, Q over the grid, q_new,
    the best normalized action (the tick's greedy action at s' is left here), trial point.
    """


ACTION_ARRAYS = ("grid", "U", "spacing", "buf")
structref.define_proxy(ActionArrays, ActionArraysType, list(ACTION_ARRAYS))
NORMALIZE_CODES = ("none", "nlms", "nlms-residual")
_BEST = 5  # the buf row holding the best normalized action


# -- the per-transition kernels -------------------------------------------------------
@njit(cache=True)
def _learn_step(ca, cp, ag, ap, lp, s, an, r, s2, terminal, replay):  # noqa: C901 numba kernel
    """One learning step; returns ``(delta, code, k, k2)``, code 1/2 = s/s' not finite.

    On return ``ca.ids[:k]``/``ca.d2[:k]`` hold the active set at s and
    ``ca.ids2[:k2]``/``ca.w2[:k2]`` the one at s' (unless terminal). ``replay``: a
    remembered transition (planning): no new case, no tick, no LRU refresh.
    """
    if not _to_z(s, ca.low, ca.factor, ca.z):
        return 0.0, 1, 0, 0
    if not terminal and not _to_z(s2, ca.low, ca.factor, ca.z2):
        return 0.0, 2, 0, 0
    Q = ca.Q
    ids = ca.ids
    w = ca.w
    ids2 = ca.ids2
    w2 = ca.w2
    last = ca.last
    m = ca.meta[0]
    N = Q.shape[1]
    buf = ag.buf
    u = buf[0]
    u2 = buf[1]
    qb = buf[2]
    qg = buf[3]
    qnew = buf[4]
    an2 = buf[_BEST]
    trial = buf[6]
    uu = _action_weights(an, ag.grid, ap.inv2a2, u)
    if not replay:
        m.tick += 1
    k = _query(ca, cp, ca.z, ids, ca.d2)
    dmin = 1e300
    for p in range(k):
        if ca.d2[p] < dmin:
            dmin = ca.d2[p]
    if not replay and (k == 0 or dmin >= cp.delta2):
        if lp.init == 1 and k > 0:
            _weights(ca.d2, k, cp.inv2s2, w)
            _qbar(Q, ids, w, k, qnew)
        elif lp.init == 2:
            for j in range(N):
                qnew[j] = lp.q_init
        else:
            for j in range(N):
                qnew[j] = r * u[j]
        if _store(ca, cp, s, ca.z, qnew) >= 0:
            k = _query(ca, cp, ca.z, ids, ca.d2)
    ww = _weights(ca.d2, k, cp.inv2s2, w)
    _qbar(Q, ids, w, k, qb)
    qsa = lp.q_default
    if k > 0:
        qsa = 0.0
        for j in range(N):
            qsa += u[j] * qb[j]
    k2 = 0
    boot = 0.0
    ww2 = 0.0
    uu2 = 0.0
    if not terminal:
        k2 = _query(ca, cp, ca.z2, ids2, ca.d22)
        if k2 > 0:
            ww2 = _weights(ca.d22, k2, cp.inv2s2, w2)
            _qbar(Q, ids2, w2, k2, qb)
            _b, boot = _best_action(qb, ag, ap, qg, u2, an2, trial)
            uu2 = _action_weights(an2, ag.grid, ap.inv2a2, u2)
        else:
            boot = lp.q_default
    gamma = lp.gamma
    delta = r + gamma * boot - qsa
    c = lp.phi * gamma
    if k2 == 0:
        c = 0.0
    norm = 1.0
    gg = ww * uu
    if lp.normalize == 1:
        norm = gg
    elif lp.normalize == 2:
        # |g - c g'|^2 with g.g' = (sum over common cases w_i w'_i) (u . u')
        common = 0.0
        p = 0
        q = 0
        while p < k and q < k2:
            if ids[p] == ids2[q]:
                common += w[p] * w2[q]
                p += 1
                q += 1
            elif ids[p] < ids2[q]:
                p += 1
            else:
                q += 1
        udot = 0.0
        for j in range(N):
            udot += u[j] * u2[j]
        norm = gg + c * c * ww2 * uu2 - 2.0 * c * common * udot
        if norm < 1e-3 * gg:
            norm = 1e-3 * gg
    if k > 0 and norm > 0.0:
        step = lp.alpha * delta / norm
        if lp.alpha_decay > 0.0:
            step /= 1.0 + m.updates / lp.alpha_decay
        for p in range(k):
            i = ids[p]
            a = step * w[p]
            for j in range(N):
                Q[i, j] += a * u[j]
            if not replay:
                last[i] = m.tick
        if c != 0.0:
            step2 = step * c
            for p in range(k2):
                i = ids2[p]
                a = step2 * w2[p]
                for j in range(N):
                    Q[i, j] -= a * u2[j]
    if not replay:
        m.updates += 1  # real transitions only (replays are counted by the memory)
    return delta, 0, k, k2


@njit(cache=True)
def _tick(ca, cp, ag, ap, lp, s, an, r, s2):
    """The fused tick: learn the non-terminal ``(s, a, r, s')``, then the greedy action at
    ``s'`` from the same query (the active set at s' does not change during the update,
    only its values): returns ``(delta, code, grid index)``, the normalized greedy action
    in ``ag.buf[_BEST]``. Bit-identical to ``_learn_step`` followed by a greedy query.
    """
    delta, code, _k, k2 = _learn_step(ca, cp, ag, ap, lp, s, an, r, s2, False, False)
    if code != 0:
        return delta, code, 0
    buf = ag.buf
    qb = buf[2]
    if k2 > 0:
        _qbar(ca.Q, ca.ids2, ca.w2, k2, qb)
    else:
        for j in range(qb.size):
            qb[j] = lp.q_default
    b, _v = _best_action(qb, ag, ap, buf[3], buf[1], buf[_BEST], buf[6])
    return delta, 0, b


@njit(cache=True)
def _greedy_at(ca, cp, ag, ap, lp, s2):
    """Greedy grid index at s2 (the normalized action is left in ``ag.buf[_BEST]``)."""
    buf = ag.buf
    qb = buf[2]
    _to_z(s2, ca.low, ca.factor, ca.z2)
    k2 = _query(ca, cp, ca.z2, ca.ids2, ca.d22)
    if k2 > 0:
        _weights(ca.d22, k2, cp.inv2s2, ca.w2)
        _qbar(ca.Q, ca.ids2, ca.w2, k2, qb)
    else:
        for j in range(qb.size):
            qb[j] = lp.q_default
    b, _v = _best_action(qb, ag, ap, buf[3], buf[1], buf[_BEST], buf[6])
    return b


@njit(cache=True)
def _replay(ca, cp, ag, ap, lp, mem, pp, n_recent, n_random):
    """Replay remembered transitions: the trajectory's previous ``n_recent`` newest first
    (the current one, just learned online, is skipped), then ``n_random`` uniform draws.
    Returns the number of updates done."""
    mm = mem.meta[0]
    done = 0
    L = mem.recent.size
    avail = min(mm.rcur, L)
    for i in range(1, min(n_recent + 1, avail)):
        q = (mm.rcur - 1 - i) % L
        e = mem.recent[q]
        if mem.stamp[e] != mem.recent_stamp[q]:
            continue  # overwritten or dropped since
        _learn_step(ca, cp, ag, ap, lp, mem.TS[e], mem.TA[e], mem.TR[e], mem.TS2[e],
                    mem.TT[e], True)  # fmt: skip
        done += 1
    for _ in range(n_random):
        if mm.nf == 0:
            break
        e = mem.filled[_rand_below(mem.rng, mm.nf)]
        _learn_step(ca, cp, ag, ap, lp, mem.TS[e], mem.TA[e], mem.TR[e], mem.TS2[e],
                    mem.TT[e], True)  # fmt: skip
        done += 1
    mm.replays += done
    return done


@njit(cache=True)
def _plan_tick(ca, cp, ag, ap, lp, mem, pp, s, an, r, s2, terminal, want):
    """The planning tick: the online update, remember the transition, spend the tick's
    replay budget, then (``want``) the greedy action at s'. Returns ``(delta, code, b)``."""
    delta, code, k, _k2 = _learn_step(ca, cp, ag, ap, lp, s, an, r, s2, terminal, False)
    if code != 0:
        return delta, code, 0
    if k > 0:
        owner = _nearest(ca.ids, ca.d2, k)
        j = _argmax(ag.buf[0])  # the grid action nearest to a (u is largest there)
        _remember(ca, mem, pp, owner, j, s, an, r, s2, terminal)
    _replay(ca, cp, ag, ap, lp, mem, pp, pp.recent, pp.replay - pp.recent)
    b = 0
    if want:
        b = _greedy_at(ca, cp, ag, ap, lp, s2)
    return delta, 0, b


@njit(cache=True)
def _greedy_batch(ca, cp, ag, ap, lp, states, out_idx, out_an, out_q):
    """Greedy grid index, normalized action and Q over the grid for each state.

    Returns the index of the first non-finite state, or -1.
    """
    buf = ag.buf
    qb = buf[2]
    qg = buf[3]
    u = buf[1]
    an = buf[_BEST]
    trial = buf[6]
    z = ca.z
    N = ca.Q.shape[1]
    for r in range(states.shape[0]):
        if not _to_z(states[r], ca.low, ca.factor, z):
            return r
        k = _query(ca, cp, z, ca.ids, ca.d2)
        if k > 0:
            _weights(ca.d2, k, cp.inv2s2, ca.w)
            _qbar(ca.Q, ca.ids, ca.w, k, qb)
        else:
            for j in range(N):
                qb[j] = lp.q_default
        b, _v = _best_action(qb, ag, ap, qg, u, an, trial)
        out_idx[r] = b
        for t in range(ag.grid.shape[1]):
            out_an[r, t] = an[t]
        for j in range(N):
            out_q[r, j] = qg[j]
    return -1


_learn_fast = EntryPoint(_learn_step)
_tick_fast = EntryPoint(_tick)
_plan_tick_fast = EntryPoint(_plan_tick)
_replay_fast = EntryPoint(_replay)
_greedy_fast = EntryPoint(_greedy_batch)


class CaseBasedLearner(Learner):
    """The paper's case-based Q-learner; see the module docstring for the model."""

    name = "case-based"

    def __init__(self, observation_space: Box, action_space, config: CaseBasedConfig, seed: int):
        super().__init__(observation_space, action_space, config, seed)
        c = config
        d = observation_space.dim
        if c.state_weights is not None and len(c.state_weights) != d:
            raise ValueError(
                f"case-based state_weights has {len(c.state_weights)} entries, the state "
                f"space has {d} dimensions"
            )
        n_grid = (
            action_space.n
            if isinstance(action_space, Discrete)
            else c.action_bins**action_space.dim
        )
        c.check_sizes(d, n_grid)
        # the value bound: reward range seen, and updates until the next clip (-1: never)
        self._r_lo, self._r_hi = math.inf, -math.inf
        self._q_lo = self._q_hi = 0.0
        self._bound_in = BOUND_EVERY if c.value_bound and c.gamma < 1 else -1
        # a cap below the natural size: the Delta_s-cells that insertions touched, which
        # estimate the cases an uncapped base would hold (about one per cell; 756 cases in
        # 737 cells on Mountain-Car); warned after max_cases evictions, then 4x, 16x, ...
        self._cap_cells: set | None = set() if c.max_cases else None
        self._cap_inserted = 0
        self._cap_warn_at = c.max_cases  # after one full turnover
        self.discrete = isinstance(action_space, Discrete)
        if self.discrete:
            n = action_space.n
            vals = np.array(action_space.values if action_space.values else range(n), float)
            span = vals.max() - vals.min()
            grid = ((vals - vals.min()) / span if span > 0 else np.zeros(n))[:, None]
            self.spacing = np.zeros(1)
        else:
            k = action_space.dim
            axes = [np.linspace(0.0, 1.0, c.action_bins)] * k
            grid = np.array(list(itertools.product(*axes)), dtype=np.float64)
            self.spacing = np.full(k, 1.0 / (c.action_bins - 1))
        self.grid = np.ascontiguousarray(grid)
        self.n_actions = N = len(grid)
        inv2a2 = 1.0 / (2.0 * c.sigma_a**2)
        self.U = np.zeros((N, N))
        for a in range(N):
            _action_weights(self.grid[a], self.grid, inv2a2, self.U[a])
        rule = density_for(d, c.case_budget)
        tau, delta, sigma = (rule[k] if v is None else v for k, v in
                             enumerate((c.tau_s, c.delta_s, c.sigma_s)))  # fmt: skip
        if delta > tau:
            raise ValueError(
                f"case-based delta_s (Delta_s = {delta!r}) must not exceed tau_s = {tau!r} "
                f"(a None length takes the density rule's value for {d} inputs: {rule})"
            )
        auto = c.tau_s is None and c.delta_s is None and c.sigma_s is None
        guard = auto if c.adapt_density is None else c.adapt_density
        weights = c.learn_weights
        if weights is None:
            weights = auto and c.state_weights is None and d >= 3
        self.density = None
        if guard or weights:
            self.density = DensityController(
                d, c.case_budget, guard=bool(guard), learn_weights=bool(weights)
            )
        self._next_adapt = self.density.adapt_every if self.density else 0
        self.cases = CaseBase(
            observation_space.low,
            observation_space.high,
            N,
            tau,
            delta,
            sigma,
            weights=c.state_weights,
            index=c.index,
            index_cell=c.index_cell,
            max_cases=c.max_cases,
            eviction=c.eviction,
        )
        self.learn_params = LearnParams(
            alpha=float(c.alpha),
            gamma=float(c.gamma),
            phi={"direct": 0.0, "residual": 1.0, "baird": float(c.phi)}[c.update],
            q_default=float(c.q_default),
            q_init=float(c.q_init),
            alpha_decay=float(c.alpha_decay),
            init=INITS.index(c.init),
            normalize=NORMALIZE_CODES.index(c.normalize),
        )
        self.action_params = ActionParams(
            inv2a2=inv2a2, refine=bool(c.frba and not self.discrete), iters=int(c.frba_iters)
        )
        self.buf = np.zeros((7, max(N, self.grid.shape[1])))
        self.actions = make_bundle(ActionArrays, ACTION_ARRAYS, self)
        self.memory = None
        self._mem_cap = self.cases.capacity
        if c.replay > 0:
            self.memory = TransitionMemory(
                self.cases.capacity, N, d, self.grid.shape[1], c.memory, c.replay_recent,
                self.seed,
            )  # fmt: skip
            self.plan_params = PlanParams(
                memory=int(c.memory),
                replay=int(c.replay),
                recent=int(c.replay_recent),
                surprise2=float(c.surprise) ** 2,
                surprise_reward=float(c.surprise_reward),
                surprise_case=c.surprise_scope == "case",
            )
        self._an = np.zeros(self.grid.shape[1])
        self._dshape = (d,)
        self._out1 = (
            np.zeros(1, dtype=np.int64),
            np.zeros((1, self.grid.shape[1])),
            np.zeros((1, self.n_actions)),
        )
        if self.discrete:
            self.a_low = np.zeros(1)
            self.a_span = np.ones(1)
        else:
            self.a_low = action_space.low
            self.a_span = action_space.span

    # -- validation helpers -----------------------------------------------------------
    def _vec(self, name: str, x) -> np.ndarray:
        # fast path: finiteness is checked inside the kernels; the entry points need
        # writeable C-contiguous float64 arrays
        if (
            type(x) is np.ndarray
            and x.dtype == np.float64
            and x.shape == self._dshape
            and x.flags.c_contiguous
            and x.flags.writeable
        ):
            return x
        return np.array(check_array(name, x, self._dshape), dtype=np.float64, order="C")

    def _batch(self, states) -> np.ndarray:
        arr = check_array("states", states)
        if arr.ndim != 2 or arr.shape[1] != self._dshape[0]:
            raise ValueError(f"states must have shape (n, {self._dshape[0]}), got {arr.shape}")
        if not (arr.flags.c_contiguous and arr.flags.writeable):
            arr = np.array(arr, order="C")
        return arr

    def _norm_action(self, action) -> np.ndarray:
        """The normalized kernel coordinates of an action."""
        if self.discrete:
            if type(action) is int and 0 <= action < self.n_actions:
                return self.grid[action]
            return self.grid[self.action_space.check("action", action)]
        a = self.action_space.check("action", action)
        return (a - self.a_low) / self.a_span

    def _to_action(self, idx: int, an: np.ndarray):
        if self.discrete:
            return int(idx)
        return self.a_low + np.clip(an, 0.0, 1.0) * self.a_span

    # -- greedy retrieval -------------------------------------------------------------
    def _greedy(self, states: np.ndarray, out=None):
        m = states.shape[0]
        cb = self.cases
        if out is None:
            out = (
                np.zeros(m, dtype=np.int64),
                np.zeros((m, self.grid.shape[1])),
                np.zeros((m, self.n_actions)),
            )
        bad = _greedy_fast(
            cb.arrays, cb.params, self.actions, self.action_params, self.learn_params,
            states, out[0], out[1], out[2],
        )  # fmt: skip
        if bad >= 0:
            raise ValueError(f"states[{bad}] must be finite, got {states[bad].tolist()}")
        return out

    def _explore(self, idx: np.ndarray, an: np.ndarray) -> None:
        """Epsilon-random and Gaussian exploration, in place, for a batch."""
        m = idx.shape[0]
        c = self.config
        rand = self.rng.random(m) < c.epsilon
        if self.discrete:
            picks = self.rng.integers(self.n_actions, size=m)
            idx[rand] = picks[rand]
            an[:] = self.grid[idx]
        else:
            uni = self.rng.random(an.shape)
            noise = self.rng.normal(0.0, 1.0, an.shape) * c.noise_std
            an[:] = np.where(rand[:, None], uni, np.clip(an + noise, 0.0, 1.0))

    # -- the Learner interface --------------------------------------------------------
    def act(self, state, explore: bool = True):
        s = self._vec("state", state)
        c = self.config
        if explore and self.rng.random() < c.epsilon:
            if self.discrete:
                return int(self.rng.integers(self.n_actions))
            return self.a_low + self.rng.random(self.grid.shape[1]) * self.a_span
        idx, an, _ = self._greedy(s[None], self._out1)
        if self.discrete:
            return int(idx[0])
        a = an[0]
        if explore and c.noise_std > 0:
            a = np.clip(a + self.rng.normal(0.0, c.noise_std, a.shape), 0.0, 1.0)
        return self.a_low + np.clip(a, 0.0, 1.0) * self.a_span

    def act_batch(self, states, explore: bool = True) -> np.ndarray:
        """Actions for many bots at once: (n,) int64 or (n, k) float64."""
        states = self._batch(states)
        idx, an, _ = self._greedy(states)
        if explore:
            self._explore(idx, an)
        if self.discrete:
            return idx
        return self.a_low + np.clip(an, 0.0, 1.0) * self.a_span

    def greedy_actions(self, states) -> np.ndarray:
        return self.act_batch(states, explore=False)

    def q_values(self, states) -> np.ndarray:
        """Interpolated Q at every grid action, shape (n, N)."""
        return self._greedy(self._batch(states))[2]

    def learn(self, state, action, reward, next_state, terminal) -> float:
        s, an, reward, s2 = self._transition(state, action, reward, next_state)
        cb = self.cases
        if self.memory is not None:
            delta, code, _b = _plan_tick_fast(
                cb.arrays, cb.params, self.actions, self.action_params, self.learn_params,
                self.memory.arrays, self.plan_params, s, an, reward, s2,
                terminal is True or bool(terminal), False,
            )  # fmt: skip
        else:
            delta, code, _k, _k2 = _learn_fast(
                cb.arrays, cb.params, self.actions, self.action_params, self.learn_params,
                s, an, reward, s2, terminal is True or bool(terminal), False,
            )  # fmt: skip
        self._after_learn(code, s, s2)
        return delta

    def _transition(self, state, action, reward, next_state):
        """Checked (s, normalized a, r, s') of one transition; widens the reward range and
        grows the case base (and memory) to take one more case. Shared by learn/learn_act."""
        s = self._vec("state", state)
        s2 = self._vec("next_state", next_state)
        an = self._norm_action(action)
        if type(reward) is not float:
            reward = float(check_array("reward", reward, ()))
        elif not math.isfinite(reward):
            raise ValueError(f"reward must be finite, got {reward!r}")
        if not self._r_lo <= reward <= self._r_hi:
            self._widen(reward)
        cb = self.cases
        if cb.n + 1 > cb.capacity or self._mem_cap != cb.capacity:
            self._grow()
        return s, an, reward, s2

    def _after_learn(self, code: int, s: np.ndarray, s2: np.ndarray) -> bool:
        """The bookkeeping after one learning kernel call; True when the density adapted
        (the case geometry changed, so a greedy action computed before it is stale)."""
        if code:
            self._raise_nonfinite(code, s, s2)
        self._bound_in -= 1
        if self._bound_in == 0:
            self._clip_values()
        if self._cap_cells is not None:
            self._watch_cap(s)
        if self.density is not None and self.cases.meta[0]["updates"] >= self._next_adapt:
            self._adapt()
            return True
        return False

    def _grow(self) -> None:
        # the memory is indexed by case slot: it must cover the case base's capacity (which
        # add_cases or set_state may also have grown)
        self.cases.reserve(1)
        if self.memory is not None:
            self.memory.fit(self.cases.capacity)
        self._mem_cap = self.cases.capacity

    def end_episode(self) -> None:
        # the trajectory ring restarts: a reset breaks the backward chain s_t -> s_{t-1}
        if self.memory is not None:
            self.memory.meta[0]["rcur"] = 0

    def plan(self, max_updates: int | None = None, max_seconds: float | None = None) -> int:
        """Spend idle time on planning: replay remembered transitions (uniform draws).

        Stops after ``max_updates`` replays or once ``max_seconds`` of wall-clock time
        have passed, whichever comes first (at least one of them must be given). Only
        ``max_updates`` is deterministic: the same calls give the same values, bit for
        bit; ``max_seconds`` depends on the machine. Returns the replays done (0 for a
        model-free learner or an empty memory).
        """
        if max_updates is None and max_seconds is None:
            raise ValueError("plan needs max_updates or max_seconds (or both)")
        if max_updates is not None and (
            isinstance(max_updates, bool) or not isinstance(max_updates, int | np.integer)
            or max_updates < 0
        ):  # fmt: skip
            raise ValueError(f"max_updates must be an integer >= 0, got {max_updates!r}")
        if max_seconds is not None and (
            isinstance(max_seconds, bool) or not isinstance(max_seconds, int | float)
            or not math.isfinite(max_seconds) or max_seconds < 0
        ):  # fmt: skip
            raise ValueError(f"max_seconds must be a finite number >= 0, got {max_seconds!r}")
        if self.memory is None:
            return 0
        cb = self.cases
        args = (cb.arrays, cb.params, self.actions, self.action_params, self.learn_params,
                self.memory.arrays, self.plan_params, 0)  # fmt: skip
        if max_seconds is None:
            return int(_replay_fast(*args, int(max_updates)))
        left = int(max_updates) if max_updates is not None else -1
        deadline = time.perf_counter() + float(max_seconds)
        done = 0
        while left != 0 and time.perf_counter() < deadline:
            chunk = 16 if left < 0 else min(16, left)
            got = int(_replay_fast(*args, chunk))
            if got == 0:
                break
            done += got
            if left > 0:
                left -= got
        return done

    def _watch_cap(self, s: np.ndarray) -> None:
        m = self.cases.meta[0]
        inserted = int(m["inserted"])
        if inserted == self._cap_inserted:
            return
        self._cap_inserted = inserted
        cb = self.cases
        if len(self._cap_cells) < 100 * cb.max_cases:
            z = (s - cb.low) * cb.factor
            self._cap_cells.add(tuple(np.floor(z / cb.delta_s).astype(np.int64).tolist()))
        evicted = int(m["evicted"])
        if evicted >= self._cap_warn_at:
            self._cap_warn_at *= 4
            need = len(self._cap_cells)
            warnings.warn(
                f"case base is full at max_cases={cb.max_cases} and evicting ({evicted} "
                f"evictions in {int(m['updates'])} updates); the states visited so far touch "
                f"{need} Delta_s-cells, and an uncapped base holds about one case per such "
                f"cell: raise max_cases to about {need}, or expect a worse policy",
                RuntimeWarning,
                stacklevel=3,
            )

    def _widen(self, reward: float) -> None:
        """A reward outside the range seen so far: widen it and the value bound."""
        self._r_lo, self._r_hi = min(self._r_lo, reward), max(self._r_hi, reward)
        c = self.config
        if c.gamma < 1:
            span = 1.0 / (1.0 - c.gamma)
            lo = min(0.0, self._r_lo * span, c.q_init, c.q_default)
            hi = max(0.0, self._r_hi * span, c.q_init, c.q_default)
            # case values are interpolation coefficients, not returns: the fit may put
            # some past the return range (clipping at it slowed learning), so the bound
            # leaves one range width of room on either side
            self._q_lo, self._q_hi = lo - (hi - lo), hi + (hi - lo)

    def _clip_values(self) -> None:
        """Project every case value into the value bound; bounds long-play drift."""
        n = self.cases.n
        q = self.cases.Q[:n]
        np.clip(q, self._q_lo, self._q_hi, out=q)
        self._bound_in = BOUND_EVERY

    def _adapt(self) -> None:
        """The density controller's periodic step: budget guard, then input weights.

        Runs at every multiple of ``adapt_every`` updates (a count saved with the case
        base, so a restored learner adapts at the same steps).
        """
        cb = self.cases
        ctl = self.density
        t = int(cb.meta[0]["updates"])
        factor, weights = ctl.propose(t, cb)
        if factor != 1.0:
            cb.set_density(cb.tau_s * factor, cb.delta_s * factor, cb.sigma_s * factor)
        if weights is not None:
            cb.set_state_weights(weights)
        ctl.record(t, cb)
        self._next_adapt = (t // ctl.adapt_every + 1) * ctl.adapt_every

    @staticmethod
    def _raise_nonfinite(code: int, s, s2):
        if code == 1:
            raise ValueError(f"state must be finite, got {s.tolist()}")
        raise ValueError(f"next_state must be finite, got {s2.tolist()}")

    def learn_act(self, state, action, reward, next_state, explore: bool = True):
        """``learn(state, action, reward, next_state, False)`` then ``act(next_state,
        explore)`` in one case-base query at ``next_state`` (the fused tick).

        Same result, same random draws as the two calls; returns the next action.
        """
        s, an, reward, s2 = self._transition(state, action, reward, next_state)
        cb = self.cases
        if self.memory is not None:
            _delta, code, b = _plan_tick_fast(
                cb.arrays, cb.params, self.actions, self.action_params, self.learn_params,
                self.memory.arrays, self.plan_params, s, an, reward, s2, False, True,
            )  # fmt: skip
        else:
            _delta, code, b = _tick_fast(
                cb.arrays, cb.params, self.actions, self.action_params, self.learn_params,
                s, an, reward, s2,
            )  # fmt: skip
        if self._after_learn(code, s, s2):
            # as learn() then act(): the greedy action at s' under the adapted geometry
            idx, an, _ = self._greedy(s2[None], self._out1)
            return self._finish_act(int(idx[0]), an[0], explore)
        return self._finish_act(b, self.buf[_BEST], explore)

    def _finish_act(self, idx: int, an: np.ndarray, explore: bool):
        """The action ``act`` returns given the greedy (idx, an): the same draws, in order."""
        c = self.config
        if explore and self.rng.random() < c.epsilon:
            if self.discrete:
                return int(self.rng.integers(self.n_actions))
            return self.a_low + self.rng.random(self.grid.shape[1]) * self.a_span
        if self.discrete:
            return int(idx)
        a = an[: self.grid.shape[1]]
        if explore and c.noise_std > 0:
            a = np.clip(a + self.rng.normal(0.0, c.noise_std, a.shape), 0.0, 1.0)
        return self.a_low + np.clip(a, 0.0, 1.0) * self.a_span

    def explain(self, state) -> dict:
        """Why the greedy action at ``state``: the active cases and the interpolation.

        Keys: ``case_ids`` (k,) int, ``centres`` (k, d), ``weights`` (k,) summing to 1 (empty
        when no case is active), ``action_grid`` (N, k_a) in the action space's units,
        ``q_cases`` (k, N), ``q`` (N,) interpolated Q over the grid, ``best_action``,
        ``state_weights`` (d,) the distance weights (learned ones with ``learn_weights``),
        ``tau_s``/``delta_s``/``sigma_s`` the current lengths.
        """
        s = self._vec("state", state)
        ids, w = self.cases.activation(s)
        idx, an, q = self._greedy(s[None])
        grid = self.grid if self.discrete else self.a_low + self.grid * self.a_span
        if self.discrete and self.action_space.values:
            grid = np.asarray(self.action_space.values, dtype=np.float64)[:, None]
        return {
            "case_ids": ids,
            "centres": self.cases.S[ids].copy(),
            "weights": w,
            "action_grid": np.array(grid, dtype=np.float64),
            "q_cases": self.cases.Q[ids].copy(),
            "q": q[0],
            "best_action": self._to_action(int(idx[0]), an[0]),
            **self._geometry(),
        }

    def _geometry(self) -> dict:
        cb = self.cases
        return {
            "state_weights": cb.state_weights.copy(),
            "tau_s": cb.tau_s,
            "delta_s": cb.delta_s,
            "sigma_s": cb.sigma_s,
        }

    def stats(self) -> dict:
        m = self.cases.counters()
        out = {
            "items": m["n"],
            "bytes": self.cases.nbytes(),
            "updates": m["updates"],
            "inserted": m["inserted"],
            "evicted": m["evicted"],
            "capacity": self.cases.capacity,
            **self._geometry(),
            "state_weights": self.cases.state_weights.tolist(),
        }
        if self.memory is not None:
            mm = self.memory.counters()
            out["bytes"] += self.memory.nbytes()
            out["remembered"] = mm["nf"]
            out["replays"] = mm["replays"]
            out["dropped"] = mm["dropped"]
        return out

    def get_state(self) -> dict[str, np.ndarray]:
        st = {f"cases_{k}": v for k, v in self.cases.get_state().items()}
        st["rng"] = rng_state_array(self.rng)
        st["action_grid"] = self.grid.copy()
        if self.memory is not None:
            mem = self.memory.get_state(self.cases.n)
            st.update({f"memory_{k}": v for k, v in mem.items()})
        st["value_bound"] = np.array([self._r_lo, self._r_hi, float(self._bound_in)])
        return st

    def set_state(self, state) -> None:
        grid = np.asarray(state["action_grid"], dtype=np.float64)
        if grid.shape != self.grid.shape or not np.array_equal(grid, self.grid):
            raise ValueError(
                f"saved action grid {grid.shape} does not match this learner's {self.grid.shape}"
            )
        has_memory = any(k.startswith("memory_") for k in state)
        if has_memory != (self.memory is not None):
            raise ValueError(
                "saved learner " + ("has" if has_memory else "has no") + " planning memory, "
                f"this one has replay = {self.config.replay}"
            )
        self.cases.set_state({k[6:]: v for k, v in state.items() if k.startswith("cases_")})
        if self.memory is not None:
            mem = {k[7:]: v for k, v in state.items() if k.startswith("memory_")}
            try:
                self.memory.set_state(mem, self.cases.n, self.cases.capacity)
            except KeyError as exc:
                raise ValueError(f"saved planning memory lacks {exc}") from exc
        if "value_bound" in state:
            vb = np.asarray(state["value_bound"], dtype=np.float64)
            on = self._bound_in > 0
            if vb.shape != (3,) or np.isnan(vb).any() or not (1 <= vb[2] <= BOUND_EVERY or not on):
                raise ValueError(f"saved value_bound must be [r_lo, r_hi, countdown], got {vb}")
            r_lo, r_hi = float(vb[0]), float(vb[1])
            if any(math.isfinite(r) and abs(r) > 1e100 for r in (r_lo, r_hi)):
                raise ValueError(f"saved value_bound reward range is out of range: {vb}")
            self._bound_in = int(vb[2]) if on else -1
        else:  # saved before the bound existed: take the values' own range as the bound
            q = self.cases.Q[: self.cases.n]
            span = 1.0 - self.config.gamma
            r_lo, r_hi = (float(q.min()) * span, float(q.max()) * span) if q.size else (0, 0)
        self._r_lo, self._r_hi = math.inf, -math.inf
        for r in (r_lo, r_hi):
            if math.isfinite(r):
                self._widen(r)
        self.rng = rng_from_state_array(state["rng"])
        if self.density is not None:
            every = self.density.adapt_every
            self._next_adapt = (self.cases.counters()["updates"] // every + 1) * every
