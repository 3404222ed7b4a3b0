"""The case-based learner's periodic density step: budget guard, input weights, thinning.

Every ``adapt_every`` learning updates (a count saved with the case base, so a restored
learner adapts at the same steps) the density controller (``navbot.learners.density``)
proposes a widening factor for ``tau_s``, ``Delta_s``, ``sigma_s`` and new input weights;
this applies them to the learner's case base, thinning the stored cases at a widening
(``thin``) and refitting the values through the change (``refit``; both in
``navbot.learners.case_thinning``).
"""

from __future__ import annotations

from navbot.learners.case_thinning import function_at_centres, refit_values, thin_cases

__all__ = ["adapt"]


def adapt(L) -> int:
    """One density step of the learner ``L``; returns the update count of the next one."""
    cb = L.cases
    ctl = L.density
    c = L.config
    t = int(cb.meta[0]["updates"])
    factor, weights = ctl.propose(t, cb)
    removed = 0
    thin = c.thin if factor != 1.0 else "off"
    snap = None  # refit: the function before the change (thin="fit" does its own)
    if c.refit and thin != "fit" and (factor != 1.0 or weights is not None):
        snap = function_at_centres(L)
    lengths = (cb.tau_s * factor, cb.delta_s * factor, cb.sigma_s * factor)
    if thin != "off":
        w = cb.state_weights if weights is None else weights
        removed = thin_cases(L, *lengths, w, thin)
    else:
        if factor != 1.0:
            cb.set_density(*lengths)
        if weights is not None:
            cb.set_state_weights(weights)
    if snap is not None:
        refit_values(L, snap)
    ctl.record(t, cb, removed)
    return (t // ctl.adapt_every + 1) * ctl.adapt_every
