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
learning steps (10 seeds), so with the wait it learns exactly as without alpha_start.
"""

from __future__ import annotations

__all__ = ["DONE", "EVERY", "WAIT", "StepAnneal"]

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
