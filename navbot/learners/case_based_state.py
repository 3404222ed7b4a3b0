"""Saving and restoring a ``CaseBasedLearner`` (its ``get_state`` / ``set_state``): the case
base, the planning memory, the value average, the reward range and the generator, as plain
arrays (saved as .npz by the brain, never pickled)."""

from __future__ import annotations

import math

import numpy as np

from navbot.learners.base import rng_from_state_array, rng_state_array
from navbot.learners.case_based_anneal import first_refine_step
from navbot.learners.case_based_config import SURVIVAL_AFTER

__all__ = ["BOUND_EVERY", "learner_state", "restore_learner_state"]

BOUND_EVERY = 256  # updates between two clips of the case values (value_bound)


def learner_state(L) -> dict[str, np.ndarray]:
    """The learner ``L``'s state as named arrays."""
    st = {f"cases_{k}": v for k, v in L.cases.get_state().items()}
    st["rng"] = rng_state_array(L.rng)
    st["action_grid"] = L.grid.copy()
    if L.memory is not None:
        mem = L.memory.get_state(L.cases.n)
        st.update({f"memory_{k}": v for k, v in mem.items()})
    st["value_bound"] = np.array([L._r_lo, L._r_hi, float(L._bound_in)])
    # bits 1 / 2: a positive / negative non-terminal reward seen; bit 4: survival_gamma in use
    st["reward_signs"] = np.array([L._signs | (4 if L.survival else 0)], dtype=np.int64)
    if L.average is not None:
        st.update({f"average_{k}": v for k, v in L.average.get_state().items()})
    if L.density is not None and L.density.freeze > 0:
        st["density_frozen"] = np.array([int(L.density.frozen)], dtype=np.int64)
    if L.agree is not None:
        st.update({f"agree_{k}": v for k, v in L.agree.get_state().items()})
    if L.budget is not None:
        st.update({f"budget_{k}": v for k, v in L.budget.get_state().items()})
    if L.config.refine_stand > 0:  # the next look at refining and the values of the last
        st["refine_next"] = np.array([L._refine_at], dtype=np.int64)
        if L._refine_q is not None:
            st["refine_q"] = L._refine_q.copy()
    return st


def restore_learner_state(L, state) -> None:
    """Restore ``L`` from ``learner_state``'s arrays; a malformed state raises ValueError."""
    grid = np.asarray(state["action_grid"], dtype=np.float64)
    if grid.shape != L.grid.shape or not np.array_equal(grid, L.grid):
        raise ValueError(
            f"saved action grid {grid.shape} does not match this learner's {L.grid.shape}"
        )
    has_memory = any(k.startswith("memory_") for k in state)
    if has_memory != (L.memory is not None):
        raise ValueError(
            "saved learner " + ("has" if has_memory else "has no") + " planning memory, "
            f"this one has replay = {L.config.replay}"
        )
    L.cases.set_state(_part(state, "cases_"))
    if L.memory is not None:
        mem = _part(state, "memory_")
        try:
            L.memory.set_state(mem, L.cases.n, L.cases.capacity)
        except KeyError as exc:
            raise ValueError(f"saved planning memory lacks {exc}") from exc
    if L.config.refine < 1.0:  # refined before it was saved: its lengths are the saved ones
        # (before _restore_discount, whose shaped_gamma switch applies the schedule)
        _restore_refine(L, state)
    _restore_discount(L, int(np.asarray(state.get("reward_signs", [0])).reshape(-1)[0]))
    if "value_bound" in state:
        vb = np.asarray(state["value_bound"], dtype=np.float64)
        on = L._bound_in > 0
        if vb.shape != (3,) or np.isnan(vb).any() or not (1 <= vb[2] <= BOUND_EVERY or not on):
            raise ValueError(f"saved value_bound must be [r_lo, r_hi, countdown], got {vb}")
        r_lo, r_hi = float(vb[0]), float(vb[1])
        if any(math.isfinite(r) and abs(r) > 1e100 for r in (r_lo, r_hi)):
            raise ValueError(f"saved value_bound reward range is out of range: {vb}")
        L._bound_in = int(vb[2]) if on else -1
    else:  # saved before the bound existed: take the values' own range as the bound
        q = L.cases.Q[: L.cases.n]
        span = 1.0 - L.config.gamma
        r_lo, r_hi = (float(q.min()) * span, float(q.max()) * span) if q.size else (0, 0)
    L._r_lo, L._r_hi = math.inf, -math.inf
    for r in (r_lo, r_hi):
        if math.isfinite(r):
            L._widen(r)
    _restore_rules(L, state)
    L._set_alpha()  # alpha_start: the step size at the restored step count and rewards
    L.rng = rng_from_state_array(state["rng"])
    if L.average is not None:  # saved without one: restart from the raw values
        avg = _part(state, "average_")
        L.average.set_state(avg, L.cases)
    if L.config.survival_gamma:  # decided once SURVIVAL_AFTER updates were learned
        L._survival_at = -1 if L.cases.counters()["updates"] >= SURVIVAL_AFTER else SURVIVAL_AFTER
    if L.density is not None:
        every = L.density.adapt_every
        L._next_adapt = (L.cases.counters()["updates"] // every + 1) * every


def _part(state, prefix: str) -> dict:
    """The arrays of one part of a saved learner (``prefix`` + name), by name."""
    return {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}


def _restore_refine(L, state) -> None:
    """refine_at's next look (and refine_stand's values at the last one) when saved."""
    L._refine_q = None
    if L.config.refine_stand > 0 and "refine_next" in state:
        nxt = np.asarray(state["refine_next"]).reshape(-1)
        if nxt.shape != (1,) or nxt.dtype.kind not in "iu" or nxt[0] < 0:
            raise ValueError(f"saved refine_next must be one step count >= 0, got {nxt}")
        L._refine_at = int(nxt[0])
        if "refine_q" in state:
            q = np.asarray(state["refine_q"], dtype=np.float64)
            if q.ndim != 2 or q.shape[1] != L.n_actions or len(q) > L.cases.n:
                raise ValueError(
                    f"saved refine_q must be (at most {L.cases.n} cases, {L.n_actions}), "
                    f"got {q.shape}"
                )
            if not np.isfinite(q).all():
                raise ValueError("saved refine_q has non-finite values")
            L._refine_q = q.copy()
        return
    # saved without them: refined once the updates passed refine_at
    done = L.cases.counters()["updates"] >= L.config.refine_at
    L._refine_at = 0 if done else first_refine_step(L.config)


def _restore_rules(L, state) -> None:
    """The opt-in rules' state (frozen weights, policy agreement, replay budget); a save
    without one starts it over (learning weights, the full step, the full budget)."""
    if L.density is not None and L.density.freeze > 0:  # saved without: not frozen yet
        frozen = np.asarray(state.get("density_frozen", [0])).reshape(-1)
        if frozen.shape != (1,) or frozen[0] not in (0, 1):
            raise ValueError(f"saved density_frozen must be [0] or [1], got {frozen.tolist()}")
        L.density.frozen = bool(frozen[0])
    if L.agree is not None:
        agree = _part(state, "agree_")
        L.agree.set_state(agree, L.n_actions)
    if L.budget is not None:
        budget = _part(state, "budget_")
        L.budget.set_state(budget, L.cases)
        L._set_replays()


def _restore_discount(L, signs: int) -> None:
    """The discount in use when saved, from the saved reward_signs bits."""
    if not 0 <= signs <= 7:
        raise ValueError(f"saved reward_signs must be 0..7, got {signs}")
    if signs & 4 and not L.config.survival_gamma:
        raise ValueError("saved learner uses survival_gamma, this one has survival_gamma = 0")
    L._signs, L.gamma = 0, float(L.config.gamma)
    L.survival = bool(signs & 4)
    if L.survival:
        L.gamma = float(L.config.survival_gamma)
    for r, bit in ((1.0, 1), (-1.0, 2)):
        if signs & bit and L._track:
            L._see_sign(r)
    L.learn_params = L.learn_params._replace(gamma=L.gamma)
