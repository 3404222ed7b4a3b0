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
    The numba kernels (``navbot.learners.case_based_kernels``) do the work, one call per
    tick; the config and presets are ``navbot.learners.case_based_config``.

Exploration: with probability ``epsilon`` a uniformly random action (a grid index, or a
point of the box); otherwise the greedy one, plus Gaussian noise of ``noise_std`` (in
normalized action units, clipped to the box) for Box actions. Epsilon may decay and wait for
pessimistic defaults (``CaseBasedConfig.epsilon_at``). All draws come from the
learner's seeded generator.
"""

from __future__ import annotations

import math

import numpy as np

from navbot.learners.base import Learner
from navbot.learners.case_based_adapt import adapt
from navbot.learners.case_based_anneal import apply_schedule, first_refine_step, make_schedule
from navbot.learners.case_based_config import (
    DEFAULT_PRESET,
    INITS,
    PRESETS,
    SURVIVAL_AFTER,
    CaseBasedConfig,
    with_default_preset,
)
from navbot.learners.case_based_inputs import CaseBasedInputs
from navbot.learners.case_based_kernels import (
    _BEST,
    NORMALIZE_CODES,
    ActionParams,
    LearnParams,
    _greedy_fast,
    _learn_fast,
    _tick_b_fast,
    action_bundle,
    action_grid,
)
from navbot.learners.case_based_state import BOUND_EVERY, learner_state, restore_learner_state
from navbot.learners.case_based_watch import CapWatch, raise_nonfinite
from navbot.learners.casebase import CaseBase
from navbot.learners.density import DensityController, density_for
from navbot.learners.planning import (
    PlanParams,
    TransitionMemory,
    check_budget,
    spend_budget,
    with_replays,
)
from navbot.learners.policy_agreement import PolicyAgreement
from navbot.learners.replay_budget import ReplayBudget
from navbot.learners.replay_kernels import _plan_tick_b_fast, _plan_tick_fast, _replay_fast
from navbot.learners.value_average import ValueAverage
from navbot.spaces import Box, Discrete, check_array

__all__ = [
    "DEFAULT_PRESET",
    "PRESETS",
    "ActionParams",
    "CaseBasedConfig",
    "CaseBasedLearner",
    "LearnParams",
    "with_default_preset",
]


class CaseBasedLearner(CaseBasedInputs, Learner):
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
        self._cap = CapWatch(c.max_cases) if c.max_cases else None
        self.gamma = float(c.gamma)  # the discount in use (shaped/survival_gamma change it)
        self._signs = 0  # bit 1 a positive, bit 2 a negative non-terminal reward seen
        self._track = bool(c.shaped_gamma or c.survival_gamma)  # signs are needed
        # survival_gamma: the update count at which it is decided (-1: decided, or off)
        self._survival_at = SURVIVAL_AFTER if c.survival_gamma else -1
        self.survival = False  # survival_gamma in use
        self.discrete = isinstance(action_space, Discrete)
        self.grid, self.spacing, self.U = action_grid(action_space, c.action_bins, c.sigma_a)
        self.n_actions = N = len(self.grid)
        inv2a2 = 1.0 / (2.0 * c.sigma_a**2)
        rule = density_for(d, c.case_budget)
        if c.case_density != 1.0:
            rule = (rule[0], rule[1] / c.case_density ** (1.0 / d), rule[2])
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
                d, c.case_budget, guard=bool(guard), learn_weights=bool(weights),
                freeze=float(c.weights_freeze),
            )  # fmt: skip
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
            max_active=c.max_active,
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
        # alpha_start's young step and refine_at's finer lengths (None: neither)
        self._anneal = make_schedule(c)
        # the step falls as the greedy policy stands (navbot.learners.policy_agreement)
        self.agree = None
        if c.alpha_agree:
            self.agree = PolicyAgreement(c.alpha_agree, c.alpha_floor, c.alpha_flips, d)
        self._refine_at, self._refine_q = first_refine_step(c), None  # next look, values there
        self._set_alpha()
        self.action_params = ActionParams(
            inv2a2=inv2a2, refine=bool(c.frba and not self.discrete), iters=int(c.frba_iters)
        )
        self.buf = np.zeros((7, max(N, self.grid.shape[1])))
        self.actions = action_bundle(self)
        self.memory = None
        self._mem_cap = self.cases.capacity
        if c.replay > 0:
            self.memory = TransitionMemory(
                self.cases.capacity, N, d, self.grid.shape[1], c.memory, c.replay_recent,
                self.seed, c.replay_cache,
            )  # fmt: skip
            self.plan_params = PlanParams(
                memory=int(c.memory), replay=int(c.replay), recent=int(c.replay_recent),
                surprise2=float(c.surprise) ** 2, surprise_reward=float(c.surprise_reward),
                surprise_case=c.surprise_scope == "case", shift_min=int(c.shift_min),
                remap=bool(c.remap), work=int(c.replay_work), bonus=float(c.replay_bonus),
                max_age=int(c.memory_age), since_change=bool(c.since_change),
            )  # fmt: skip
        # the tick's replays from the values' drift (navbot.learners.replay_budget)
        self.budget = None
        if self.memory is not None and c.replay_budget > 0:
            self.budget = ReplayBudget(c.replay_budget, c.replay_min, c.replay, c.replay_settle)
        # the greedy policy's values: a Polyak average of Q (navbot.learners.value_average)
        self.average = ValueAverage.of(self.cases, c)
        self._rows = list(self.grid)  # the grid actions' rows, without a view per call
        self._tb_key: tuple = (None, None, None, None)  # learn_act's bundle struct, built lazily
        self._tb = None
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

    # -- greedy retrieval -------------------------------------------------------------
    def _greedy(self, states: np.ndarray, out=None, average: bool = False):
        m = states.shape[0]
        cb = self.cases
        arrays = self.average.arrays(cb) if average and self.average else cb.arrays
        if out is None:
            out = (
                np.zeros(m, dtype=np.int64),
                np.zeros((m, self.grid.shape[1])),
                np.zeros((m, self.n_actions)),
            )
        bad = _greedy_fast(
            arrays, cb.params, self.actions, self.action_params, self.learn_params,
            states, out[0], out[1], out[2],
        )  # fmt: skip
        if bad >= 0:
            raise ValueError(f"states[{bad}] must be finite, got {states[bad].tolist()}")
        return out

    def _explore(self, idx: np.ndarray, an: np.ndarray) -> None:
        """Epsilon-random and Gaussian exploration, in place, for a batch."""
        m = idx.shape[0]
        c = self.config
        rand = self.rng.random(m) < self._epsilon()
        if self.discrete:
            picks = self.rng.integers(self.n_actions, size=m)
            idx[rand] = picks[rand]
            an[:] = self.grid[idx]
        else:
            uni = self.rng.random(an.shape)
            noise = self.rng.normal(0.0, 1.0, an.shape) * c.noise_std
            an[:] = np.where(rand[:, None], uni, np.clip(an + noise, 0.0, 1.0))

    def _epsilon(self) -> float:
        c = self.config
        if c.epsilon_when == "always":
            if c.epsilon_decay == 0.0:
                return c.epsilon  # what epsilon_at gives, without reading the counters
        elif not self._r_hi > (1.0 - c.gamma) * c.q_default:
            return 0.0  # epsilon_at's pessimistic wait (q_default_optimistic), no call
        return c.epsilon_at(int(self.cases.meta_i[2]), self._r_hi)

    # -- the Learner interface --------------------------------------------------------
    def act(self, state, explore: bool = True):
        s = self._vec("state", state)
        c = self.config
        if explore and c.epsilon > 0 and self.rng.random() < self._epsilon():
            if self.discrete:
                return int(self.rng.integers(self.n_actions))
            return self.a_low + self.rng.random(self.grid.shape[1]) * self.a_span
        idx, an, _ = self._greedy(s[None], self._out1, not explore)
        if self.discrete:
            return int(idx[0])
        a = an[0]
        if explore and c.noise_std > 0:
            a = np.clip(a + self.rng.normal(0.0, c.noise_std, a.shape), 0.0, 1.0)
        return self.a_low + np.clip(a, 0.0, 1.0) * self.a_span

    def act_batch(self, states, explore: bool = True) -> np.ndarray:
        """Actions for many bots at once: (n,) int64 or (n, k) float64."""
        states = self._batch(states)
        idx, an, _ = self._greedy(states, None, not explore)
        if explore:
            self._explore(idx, an)
        if self.discrete:
            return idx
        return self.a_low + np.clip(an, 0.0, 1.0) * self.a_span

    def greedy_actions(self, states) -> np.ndarray:
        return self.act_batch(states, explore=False)

    def q_values(self, states) -> np.ndarray:
        """Interpolated Q at every grid action, shape (n, N) (the greedy policy's values:
        the averaged copy with ``value_average``)."""
        return self._greedy(self._batch(states), None, True)[2]

    def learn(self, state, action, reward, next_state, terminal) -> float:
        s, an, reward, s2 = self._transition(state, action, reward, next_state)
        if self._signs != 3 and not terminal and self._track:
            self._see_sign(reward)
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
        self._make_room(reward)
        return s, an, reward, s2

    def _make_room(self, reward: float) -> None:
        """Before a learning step: widen the reward range to a checked ``reward``; grow the
        case base (and memory) to take one more case."""
        if not self._r_lo <= reward <= self._r_hi:
            self._widen(reward)
        cb = self.cases
        cap = cb.Z.shape[0]
        if cb.meta_i[0] >= cap or self._mem_cap != cap:
            self._grow()

    def _after_learn(self, code: int, s: np.ndarray, s2: np.ndarray) -> bool:
        """The bookkeeping after one learning kernel call; True when the density adapted
        (the case geometry changed, so a greedy action computed before it is stale)."""
        if code:
            raise_nonfinite(code, s, s2)
        self._bound_in -= 1
        if self._bound_in == 0:
            self._clip_values()
        if self._cap is not None:
            self._cap(self.cases, s)
        an = self._anneal
        refined = an is not None and self.cases.meta_i[2] >= an.next and self._set_alpha()
        if self.average is not None:
            self.average.tick(self.cases, self.memory)
        if self.budget is not None and self.budget.tick(self.cases, self.memory):
            self._set_replays()
        if self.agree is not None and self.agree.tick(self, s):
            self._set_alpha()
            refined = True  # the greedy queries used the scratch the fused tick reads
        if self._survival_at >= 0 and self.cases.meta_i[2] >= self._survival_at:
            self._survival_at = -1
            if self._signs == 1:
                self._set_gamma(float(self.config.survival_gamma))
                self.survival = True
        if self.density is not None and self.cases.meta_i[2] >= self._next_adapt:
            self._adapt()
            return True
        return refined

    def _set_replays(self) -> None:
        """The replay budget's count into the tick's parameters (and its bundle)."""
        b, c = self.budget, self.config
        self.plan_params = with_replays(self.plan_params, b.replays, c.replay_recent)
        self._tb_key = (None, None, None, None)

    def _set_alpha(self) -> bool:
        """alpha_start's step size and refine_at's lengths at the learning-step count (True:
        the geometry changed); navbot.learners.case_based_anneal.apply."""
        refined = self._anneal is not None and apply_schedule(self)
        if self.agree is not None:  # the schedule's (or the config's) step, scaled
            base = self.learn_params.alpha if self._anneal is not None else self.config.alpha
            self.learn_params = self.learn_params._replace(alpha=base * self.agree.factor)
        return refined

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
        check_budget(max_updates, max_seconds)
        if self.memory is None:
            return 0
        cb = self.cases
        args = (cb.arrays, cb.params, self.actions, self.action_params, self.learn_params,
                self.memory.arrays, self.plan_params, 0)  # fmt: skip
        # idle-time replays: max_updates bounds them, not the tick's replay_work
        return spend_budget(lambda n: int(_replay_fast(*args, n, 0)), max_updates, max_seconds)

    def _see_sign(self, reward: float) -> None:
        """shaped_gamma: non-terminal rewards of both signs (a shaped, progress-like
        reward) switch the discount to shaped_gamma, once."""
        self._signs |= 1 if reward > 0 else (2 if reward < 0 else 0)
        if self._signs == 3 and self.config.shaped_gamma:
            self._set_gamma(float(self.config.shaped_gamma))
            self._set_alpha()

    def _set_gamma(self, gamma: float) -> None:
        """The discount in use becomes ``gamma`` (the value bound follows it)."""
        self.gamma = gamma
        self.learn_params = self.learn_params._replace(gamma=gamma)
        for r in (self._r_lo, self._r_hi):
            if math.isfinite(r):
                self._widen(r)

    def _widen(self, reward: float) -> None:
        """A reward outside the range seen so far: widen it and the value bound."""
        self._r_lo, self._r_hi = min(self._r_lo, reward), max(self._r_hi, reward)
        c = self.config
        if self.gamma < 1:
            span = 1.0 / (1.0 - self.gamma)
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
        """The density controller's periodic step (navbot.learners.case_based_adapt)."""
        self._next_adapt = adapt(self)

    def learn_act(self, state, action, reward, next_state, explore: bool = True):
        """``learn(state, action, reward, next_state, False)`` then ``act(next_state,
        explore)`` in one case-base query at ``next_state`` (the fused tick).

        Same result, same random draws as the two calls; returns the next action.
        """
        s, an, reward, s2 = self._transition(state, action, reward, next_state)
        return self._fused_tick(s, an, reward, s2, explore)

    def _learn_act_owned(self, s, action, reward: float, s2, explore: bool = True):
        """``learn_act`` for a caller whose inputs are already checked (NavBrain's tick):
        ``s``/``s2`` its own float64 C-contiguous writeable arrays of the state's shape
        (finiteness is checked in the kernel), ``reward`` a finite float, ``action`` one
        this learner returned. Skips ``_transition``'s checks, nothing else."""
        self._make_room(reward)
        return self._fused_tick(s, self._norm_action(action), reward, s2, explore)

    def _fused_tick(self, s, an, reward: float, s2, explore: bool):
        """The fused tick on checked inputs (``learn_act`` after ``_transition``)."""
        c = self.config
        if self._signs != 3 and self._track:
            self._see_sign(reward)
        cb = self.cases
        # one struct of every bundle (rebuilt when one is replaced), called through the
        # compiled entry point itself once known: ~1 us less argument handling a tick
        mem = self.memory
        key = self._tb_key
        if (
            key[0] is not cb.arrays
            or key[1] is not cb.params
            or key[2] is not self.learn_params
            or (mem is not None and key[3] is not mem.arrays)
        ):
            self._tick_bundle()
        if mem is not None:
            f = getattr(_plan_tick_b_fast, "entry", None) or _plan_tick_b_fast
            b = f(self._tb, s, an, reward, s2, False, True)
        else:
            f = getattr(_tick_b_fast, "entry", None) or _tick_b_fast
            b = f(self._tb, s, an, reward, s2)
        adapted = self._after_learn(0 if b >= 0 else -b, s, s2)  # b < 0: minus the code
        if adapted or (not explore and self.average is not None):
            # as learn() then act(): the greedy action at s' under the adapted geometry,
            # or from the averaged values
            idx, an, _ = self._greedy(s2[None], self._out1, not explore)
            return self._finish_act(int(idx[0]), an[0], explore)
        if self.discrete:  # what _finish_act returns, without its call
            if explore and c.epsilon > 0 and self.rng.random() < self._epsilon():
                return int(self.rng.integers(self.n_actions))
            return b
        return self._finish_act(b, self.buf[_BEST], explore)

    def _finish_act(self, idx: int, an: np.ndarray, explore: bool):
        """The action ``act`` returns given the greedy (idx, an): the same draws, in order."""
        c = self.config
        if explore and c.epsilon > 0 and self.rng.random() < self._epsilon():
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
        idx, an, q = self._greedy(s[None], None, True)
        values = self.cases.Q if self.average is None else self.average.arrays(self.cases).Q
        grid = self.grid if self.discrete else self.a_low + self.grid * self.a_span
        if self.discrete and self.action_space.values:
            grid = np.asarray(self.action_space.values, dtype=np.float64)[:, None]
        return {
            "case_ids": ids,
            "centres": self.cases.S[ids].copy(),
            "weights": w,
            "action_grid": np.array(grid, dtype=np.float64),
            "q_cases": values[ids].copy(),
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
        if self.budget is not None:
            out["replay_budget"] = self.budget.replays
        return out

    def get_state(self) -> dict[str, np.ndarray]:
        return learner_state(self)

    def set_state(self, state) -> None:
        restore_learner_state(self, state)
