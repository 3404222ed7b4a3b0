"""Case density and distance weights that adapt to the inputs (defaults for any task).

The activation radius ``tau_s``, the density threshold ``Delta_s`` and the kernel width
``sigma_s`` are lengths in normalized state units, but what a length covers depends on the
number of inputs ``d``: ``n`` cases spaced ``Delta_s`` apart cover a volume of about
``n Delta_s^d``. Three rules turn "a few inputs and a case budget" into a case base.

Density rule (:func:`density_for`)
    ``Delta_s = 0.03 * 2^(max(d - 4, 0) / 2) * (budget_ref / budget)^(1 / d)``,
    ``tau_s = 10 / 3 Delta_s``, ``sigma_s = tau_s / 2``.
    At the default budget this is the Mountain-Car setting (0.03, 0.1, 0.05) up to 4
    inputs, then ``sqrt(2)`` wider per extra input (0.06 at 6, 0.12 at 8). Measured, not
    derived: CartPole (4 inputs) learns at 0.03 and does worse at 0.06; visited states lie
    near a manifold of lower dimension than ``d`` (Acrobot's cos/sin pairs lie on circles),
    so the spacing must grow with ``d`` more slowly than a full box's ``budget^(-1/d)``
    would say, and the budget guard below widens it further where the data need it. The
    budget enters as ``budget^(-1/d)``, the covering law.

Budget guard (:class:`DensityController`)
    ``case_budget`` is the number of cases allowed at ``BUDGET_STEPS`` (50k) learning steps;
    before and after, the allowance grows as ``budget * sqrt(t / 50k)``, so the case count
    grows sublinearly with steps. Every ``adapt_every`` steps, if the count exceeds the
    allowance by more than 10 % and the cases stored in the last window exceed the
    allowance's growth over it (``room``), and the count is above a quarter of the budget
    (no early widening of a small base), all three lengths grow by
    ``min(1.25, (new / room)^(1 / d))`` (``Delta_s`` at most 0.5): new cases are then
    stored more sparsely, where the visited states are (a case is only ever stored at a
    visited state; stored cases are never removed, hence the rate test). The guard
    never shrinks the lengths, so a task that stays within budget (Mountain-Car) runs
    exactly as with fixed settings. ``max_cases`` stays the hard memory cap.

Input weights (:func:`input_weights`, on from 3 inputs)
    The paper's distance is weighted. Each input's weight comes from two measured
    quantities: its extent ``e_t`` (the spread of the stored case centres along it, in
    normalized units, times sqrt(12): 1 for a uniform spread over the box) and its
    relevance ``g_t``, the rms slope of Q along it near the cases (:func:`relevance`: a
    ridge regression of the neighbours' values on their offsets, around a deterministic
    sample of up to 256 cases). ``sqrt(w_t) ~ (g_t e_t)^p / e_t`` with ``p = 0.5``:
    ``g_t e_t`` is how much Q changes across the visited extent, so an input Q does not
    depend on is squeezed and a narrow input Q does depend on (Acrobot's angular
    velocities, CartPole's cart position under a good policy) is stretched. The weights
    are normalized to a geometric mean of 1 (the density rule stays calibrated), clipped
    to ``[1/64, 64]``, and each update moves them half-way (geometric mean of old and
    new). With ``freeze`` (``CaseBasedConfig.weights_freeze``) they stop once an update
    moves none of them by more than that factor in log. Changing them rescales every
    stored centre and rebuilds the index (``CaseBase.set_state_weights``); nothing random
    is involved, so equal seeds give equal runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DensityController", "density_for", "input_weights", "relevance"]

#: the case budget the density rule is calibrated for (cases at BUDGET_STEPS steps)
DEFAULT_BUDGET = 4000
#: learning steps at which the budget applies (sqrt growth before and after)
BUDGET_STEPS = 50_000
#: Delta_s at d = 2 and the default budget (the Mountain-Car setting)
DELTA_2D = 0.03
TAU_PER_DELTA = 10.0 / 3.0
#: up to this many inputs Delta_s stays at DELTA_2D (times the budget factor)
FLAT_DIMS = 4
#: the budget guard never widens Delta_s beyond this (half the box)
MAX_DELTA = 0.5
SIGMA_PER_TAU = 0.5


def density_for(dim: int, case_budget: int = DEFAULT_BUDGET) -> tuple[float, float, float]:
    """``(tau_s, delta_s, sigma_s)`` for ``dim`` inputs and a case budget (module docstring)."""
    if isinstance(dim, bool) or not isinstance(dim, int | np.integer) or dim < 1:
        raise ValueError(f"density: dim must be an integer >= 1, got {dim!r}")
    if isinstance(case_budget, bool) or not isinstance(case_budget, int | np.integer):
        raise ValueError(f"density: case_budget must be an integer >= 1, got {case_budget!r}")
    if case_budget < 1:
        raise ValueError(f"density: case_budget must be an integer >= 1, got {case_budget!r}")
    d = int(dim)
    delta = DELTA_2D * 2.0 ** (max(d - FLAT_DIMS, 0) / 2.0)
    delta *= (DEFAULT_BUDGET / case_budget) ** (1.0 / d)
    tau = TAU_PER_DELTA * delta
    return float(tau), float(delta), float(SIGMA_PER_TAU * tau)


def allowed_cases(steps: int, case_budget: int) -> float:
    """Cases the budget guard allows after ``steps`` learning steps (sqrt growth)."""
    return case_budget * math.sqrt(max(steps, 1) / BUDGET_STEPS)


def relevance(
    centres: np.ndarray,
    q: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    weights: np.ndarray,
    tau: float,
    sample: int = 256,
    min_neighbours: int = 4,
) -> tuple[np.ndarray, int]:
    """RMS slope of Q along each input, in normalized units, and the cases it used.

    For a deterministic sample of case centres (every ``n // sample``-th), a ridge
    regression of the neighbours' values on their offsets (neighbours: cases within
    ``tau`` in the current weighted metric; kernel-free, equal weights) gives a local
    gradient per action; the result is the root mean square over sampled cases and
    actions. Returns zeros and 0 when too few cases have neighbours.
    """
    n, d = centres.shape
    if n < 2:
        return np.zeros(d), 0
    x = (centres - low) / (high - low)
    z = x * np.sqrt(weights)
    picks = np.arange(0, n, max(1, n // sample))[:sample]
    acc = np.zeros(d)
    used = 0
    tau2 = tau * tau
    for i in picks:
        dz = z - z[i]
        near = np.flatnonzero(np.einsum("ij,ij->i", dz, dz) < tau2)
        near = near[near != i]
        if near.size < max(min_neighbours, 2):
            continue
        X = x[near] - x[i]
        Y = q[near] - q[i]
        lam = 1e-3 * np.trace(X.T @ X) / d + 1e-12
        g = np.linalg.solve(X.T @ X + lam * np.eye(d), X.T @ Y)  # (d, N)
        acc += np.mean(g * g, axis=1)
        used += 1
    if used == 0:
        return np.zeros(d), 0
    return np.sqrt(acc / used), used


def input_weights(
    extent: np.ndarray, slope: np.ndarray, rel_power: float = 0.5, max_ratio: float = 8.0
) -> np.ndarray:
    """Distance weights ``w_t`` (geometric mean 1) from extents and relevance slopes."""
    e = np.maximum(np.asarray(extent, dtype=np.float64), 1e-6)
    g = np.asarray(slope, dtype=np.float64)
    if np.any(g > 0):
        g = np.maximum(g, 1e-3 * g.max())
        # Q varies by g_t * e_t across the visited extent; the weight follows that variation
        root = (g * e) ** rel_power / e
    else:
        root = 1.0 / e
    root = root / math.exp(np.mean(np.log(root)))
    root = np.clip(root, 1.0 / max_ratio, max_ratio)
    return root * root


@dataclass
class DensityController:
    """Budget guard and input-weight learning for one case base (module docstring).

    ``history`` holds one row per adaptation: step, cases, tau_s, delta_s, sigma_s and
    the weights (for ``stats()``, ``explain()`` and the weights-over-time plot).
    """

    dim: int
    case_budget: int = DEFAULT_BUDGET
    adapt_every: int = 1000
    guard: bool = True
    learn_weights: bool = True
    weights_from: int = 2000
    rel_power: float = 0.5
    max_ratio: float = 8.0
    freeze: float = 0.0

    def __post_init__(self) -> None:
        self.history: list[dict] = []
        self._inserted = 0
        self.frozen = False  # freeze: the weights stand (an update moved none by > freeze)

    def record(self, steps: int, cb, removed: int = 0) -> None:
        self.history.append(
            {
                "steps": int(steps),
                "cases": cb.n,
                "removed": int(removed),
                "tau_s": cb.tau_s,
                "delta_s": cb.delta_s,
                "sigma_s": cb.sigma_s,
                "weights": cb.state_weights.tolist(),
            }
        )

    def target(self, steps: int) -> float:
        return allowed_cases(steps, self.case_budget)

    def propose(self, steps: int, cb) -> tuple[float, np.ndarray | None]:
        """``(length factor >= 1, new weights or None)`` for the case base ``cb`` now."""
        n = cb.n
        factor = 1.0
        allowed = self.target(steps)
        inserted = cb.counters()["inserted"]
        new_cases = inserted - self._inserted
        self._inserted = inserted
        # the schedule's growth over this window; stored cases are never removed, so the
        # guard reacts to the insertion rate, not only to the total (no runaway widening)
        room = allowed - self.target(max(steps - self.adapt_every, 0))
        # a base under a quarter of the budget is never thinned: a task that explores fast
        # (Mountain-Car fills its box in ~2k steps) is not widened by the early sqrt schedule
        if self.guard and n > max(1.1 * allowed, self.case_budget / 4) and new_cases > room:
            factor = min(1.25, (new_cases / max(room, 1.0)) ** (1.0 / self.dim))
            factor = min(factor, MAX_DELTA / cb.delta_s)
            factor = max(factor, 1.0)
        weights = None
        if (
            self.learn_weights
            and not self.frozen
            and steps >= self.weights_from
            and n >= 4 * self.dim
        ):
            S = cb.S[:n]
            ext = S.std(axis=0) / (cb.high - cb.low) * math.sqrt(12.0)
            slope, used = relevance(S, cb.Q[:n], cb.low, cb.high, cb.state_weights, cb.tau_s)
            if used >= 8:
                new = input_weights(ext, slope, self.rel_power, self.max_ratio)
                weights = np.sqrt(new * cb.state_weights)  # half-way (geometric)
                weights = weights / math.exp(np.mean(np.log(weights)))
                if self.freeze > 0:  # this update still applies, the next ones do not
                    moved = float(np.max(np.abs(np.log(weights / cb.state_weights))))
                    self.frozen = moved <= self.freeze
        return factor, weights
