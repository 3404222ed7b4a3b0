"""A larger step size while the case base is young: ``alpha_start`` annealed to ``alpha``.

``CaseBasedConfig.alpha_start`` (0: off) is the step size up to learning step
``alpha_hold``; over the next ``alpha_ramp`` steps it falls linearly to ``alpha``, which
it keeps from then on. The first ``WAIT`` learning steps are at ``alpha``: a shaped reward
shows both signs within them, so such a world never takes a young step (below). Early on
the values are far from their fixed point and the noise of a large step costs little;
later a small step keeps the greedy policy precise.
Measured on Mountain-Car (planning preset, 0.3 for 3k steps, then to 0.1 by 8k):
docs/notes/issue-11.md, session 5.

The step size is a function of the learner's count of real learning steps (the case
base's ``updates`` counter, saved with it), taken every ``EVERY`` steps, so a run repeats
bit for bit and a restored learner continues on the same schedule. Replays (``replay``,
``plan()``) use the step size in force. Once ``shaped_gamma`` switches the discount (a
shaped reward, e.g. the arena's progress) the step is ``alpha``: with the young step the
arena's default learner lost its quick pillars run (success 0.125 against 0.69), and with
two young updates before the switch still 0.44. The arena's pillars switch after 2-6
learning steps (10 seeds), so with the wait it learns exactly as without alpha_start. A
reward above what Q = q_default assumes (CartPole's +1, the arena's progress) ends it too:
CartPole then solved later (issue 11 note, session 6).

``CaseBasedConfig.refine_at`` / ``refine`` (the same schedule's one event): at that
learning step tau_s, Delta_s and sigma_s shrink by ``refine``; the stored cases stay and
new ones fill in at the finer Delta_s. The lengths are saved with the case base, so a
restored learner past ``refine_at`` does not shrink them again. With ``refine_stand`` the
refine waits, from ``refine_at`` on, for the values to stand: it comes at the first check
(every ``STAND_EVERY`` learning steps) where the case values moved, since the check before,
by less than ``refine_stand`` times their mean magnitude (mean absolute change over the
cases present at both checks). ``refine_fit``: at the refine the case values are fitted
so the finer geometry interpolates the function before it at the case centres (as
``refit`` does at a widening): without it the greedy policy jumps with the kernel, and
Gymnasium's MountainCar-v0 lost its first solves to that jump. Like the young step, a
refine never happens once a shaped reward (shaped_gamma switched) or a reward above what
Q = q_default assumes has been seen (the arena, CartPole): it is measured only where the
values fall from an optimistic start (Mountain-Car, Acrobot).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "DONE",
    "EVERY",
    "STAND_EVERY",
    "WAIT",
    "StepAnneal",
    "apply_schedule",
    "first_refine_step",
    "make_schedule",
]

EVERY = 32  # learning steps between two step-size changes while annealing
WAIT = 2 * EVERY  # learning steps at alpha before the young step begins
DONE = 2**62  # the next change of a finished schedule: never
STAND_EVERY = 500  # learning steps between two looks at the values (refine_stand)


class StepAnneal:
    """The step size ``alpha(t)`` after ``t`` learning steps, and when it next changes."""

    def __init__(self, start: float, end: float, hold: int, ramp: int):
        self.start, self.end = float(start), float(end)
        self.hold, self.ramp = int(hold), int(ramp)
        self.next = 0  # the learning step at which the step size is next recomputed

    def alpha(self, t: int) -> float:
        """The step size in force from learning step ``t`` (rounded down to EVERY)."""
        t -= t % EVERY
        if t < WAIT:
            return self.end
        if t < self.hold:
            return self.start
        if t >= self.hold + self.ramp:
            return self.end
        f = (t - self.hold) / self.ramp
        return self.start + f * (self.end - self.start)

    def at(self, t: int) -> float:
        """The step size from step ``t`` on; sets ``next`` (DONE once it stays ``end``)."""
        a = self.alpha(t)
        nxt = t - t % EVERY + EVERY
        self.next = nxt if nxt - EVERY < self.hold + self.ramp else DONE
        return a


def make_schedule(c) -> StepAnneal | None:
    """The schedule of a CaseBasedConfig ``c`` (None without alpha_start and refine_at)."""
    if c.alpha_start > 0:
        return StepAnneal(c.alpha_start, c.alpha, c.alpha_hold, c.alpha_ramp)
    if c.refine_at > 0:
        return StepAnneal(c.alpha, c.alpha, 0, 0)
    return None


def first_refine_step(c) -> int:
    """The learning step at which a CaseBasedConfig ``c``'s schedule first looks at
    refining (0: never): refine_at, or with refine_stand the values' first look, one
    STAND_EVERY before it."""
    if c.refine_at <= 0:
        return 0
    return max(1, c.refine_at - STAND_EVERY) if c.refine_stand > 0 else int(c.refine_at)


def _refine_due(L, t: int) -> bool:
    """At a look (``L._refine_at`` reached): True to refine now. With refine_stand, keeps
    the values for the next look and sets it, unless they stood since the last one."""
    c = L.config
    if c.refine_stand <= 0:
        return True
    n = L.cases.n
    q, prev = L.cases.Q[:n], L._refine_q
    if prev is not None and t >= c.refine_at:
        m = min(len(prev), n)
        if m and np.abs(q[:m] - prev[:m]).mean() < c.refine_stand * np.abs(q[:m]).mean():
            return True
    L._refine_q = q.copy()
    L._refine_at = t + STAND_EVERY
    return False


def _refine(L) -> None:
    """refine_at's finer lengths; with refine_fit the values are fitted so the finer
    geometry interpolates the function before it at the case centres."""
    from navbot.learners.case_thinning import function_at_centres, refit_values

    cb, f = L.cases, L.config.refine
    snap = function_at_centres(L) if L.config.refine_fit else None
    cb.set_density(cb.tau_s * f, cb.delta_s * f, cb.sigma_s * f)
    if snap is not None:
        refit_values(L, snap)


def apply_schedule(L) -> bool:
    """The case-based learner ``L``'s step size at its learning-step count, and refine_at's
    lengths once reached (True then: the geometry changed). ``L._refine_at`` is the step
    still to refine at (0: done or never)."""
    an, c = L._anneal, L.config
    t = int(L.cases.meta_i[2])
    # a shaped reward (shaped_gamma switched), or a reward above what Q = q_default
    # assumes (epsilon_when's "pessimistic" test): alpha from then on, and no refine
    gated = (L._signs == 3 and c.shaped_gamma) or not c.q_default_optimistic(L._r_hi)
    if gated and 0 < L._refine_at <= t:
        L._refine_at, L._refine_q = 0, None
    refined = 0 < L._refine_at <= t and _refine_due(L, t)
    if refined:
        L._refine_at, L._refine_q = 0, None
        _refine(L)
    if gated:
        an.next, alpha = DONE, c.alpha
    else:
        alpha = an.at(t)
    if L._refine_at > 0:
        an.next = min(an.next, L._refine_at)
    L.learn_params = L.learn_params._replace(alpha=alpha)
    return refined
