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
restored learner past ``refine_at`` does not shrink them again.
"""

from __future__ import annotations

__all__ = ["DONE", "EVERY", "WAIT", "StepAnneal", "apply_schedule", "make_schedule"]

EVERY = 32  # learning steps between two step-size changes while annealing
WAIT = 2 * EVERY  # learning steps at alpha before the young step begins
DONE = 2**62  # the next change of a finished schedule: never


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


def apply_schedule(L) -> bool:
    """The case-based learner ``L``'s step size at its learning-step count, and refine_at's
    lengths once reached (True then: the geometry changed). ``L._refine_at`` is the step
    still to refine at (0: done or never)."""
    an, c = L._anneal, L.config
    t = int(L.cases.meta_i[2])
    refined = 0 < L._refine_at <= t
    if refined:
        L._refine_at = 0
        cb, f = L.cases, c.refine
        cb.set_density(cb.tau_s * f, cb.delta_s * f, cb.sigma_s * f)
    if (L._signs == 3 and c.shaped_gamma) or L._r_hi > (1.0 - c.gamma) * c.q_default:
        # a shaped reward (shaped_gamma switched), or a reward above what Q = q_default
        # assumes (epsilon_when's "pessimistic" test): alpha from then on
        an.next, alpha = DONE, c.alpha
    else:
        alpha = an.at(t)
    if L._refine_at > 0:
        an.next = min(an.next, L._refine_at)
    L.learn_params = L.learn_params._replace(alpha=alpha)
    return refined
