"""Thinning the case base at the budget guard's widenings (navbot.learners.case_thinning)."""

import numpy as np
import pytest
from drivers import walk4

from navbot.learners.case_based import CaseBasedConfig, CaseBasedLearner
from navbot.spaces import Box, Discrete

PLAN = {"preset": "planning", "replay": 5, "case_budget": 100, "learn_weights": False}


def _run(config, steps=2500, seed=0):
    return walk4(config, steps, seed, episode=200)


def _min_gap(L) -> float:
    Z = L.cases.Z[: L.cases.n]
    d2 = ((Z[:, None, :] - Z[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    return float(np.sqrt(d2.min()))


@pytest.mark.parametrize("mode", ["keep", "fit"])
def test_a_widening_thins_the_cases_to_the_new_spacing_and_refiles_the_memory(mode):
    on = _run({**PLAN, "thin": mode})
    widened = [h for h in on.density.history if h["removed"] > 0]
    assert widened, "the guard never widened: the test does not test thinning"
    # right after a widening no two cases lie closer than the new Delta_s
    first = widened[0]
    ref = _run({**PLAN, "thin": mode}, steps=first["steps"])
    assert ref.density.history[-1]["removed"] == first["removed"]
    assert _min_gap(ref) >= ref.cases.delta_s
    # every remembered transition sits under a case, its entries consistent
    mem, n, N, m = ref.memory, ref.cases.n, ref.n_actions, ref.memory.memory
    nf = int(mem.meta[0]["nf"])
    filled = mem.filled[:nf]
    assert nf > 0 and len(set(filled.tolist())) == nf and filled.max() < n * N * m
    assert np.all(mem.stamp[filled] > 0) and np.all(mem.fpos[filled] == np.arange(nf))
    owner = filled // (N * m)
    d = np.sqrt(((ref.cases.scale(mem.TS[filled]) - ref.cases.Z[owner]) ** 2).sum(-1))
    assert np.all(d < ref.cases.tau_s)
    # the learner goes on learning, and replays still run
    assert on.stats()["replays"] > ref.stats()["replays"]
    assert np.all(np.isfinite(on.cases.Q[: on.cases.n]))


def test_thinning_is_deterministic_and_survives_a_save():
    a, b = _run({**PLAN, "thin": "fit"}), _run({**PLAN, "thin": "fit"})
    assert np.array_equal(a.cases.Q[: a.cases.n], b.cases.Q[: b.cases.n])
    st = a.get_state()
    c = CaseBasedLearner(
        Box(np.zeros(4), np.ones(4)), Discrete(2), CaseBasedConfig(**PLAN, thin="fit"), 0
    )
    c.set_state(st)
    s = np.full(4, 0.4)
    assert np.array_equal(c.q_values(s[None]), a.q_values(s[None]))


def test_fit_keeps_the_greedy_values_closer_than_keep_and_keep_keeps_the_rows():
    # one widening at the same step, applied by hand to equal learners
    L = _run(PLAN, steps=1500)
    cb = L.cases
    probe = cb.S[: cb.n : 7].copy()
    before = L.q_values(probe)
    f = 1.25
    from navbot.learners.case_thinning import thin_cases

    M = _run(PLAN, steps=1500)
    kept_rows = {tuple(r) for r in M.cases.S[: M.cases.n]}
    lengths = (cb.tau_s * f, cb.delta_s * f, cb.sigma_s * f)
    removed = thin_cases(M, *lengths, cb.state_weights, "keep")
    assert removed > 0 and M.cases.n == cb.n - removed
    assert {tuple(r) for r in M.cases.S[: M.cases.n]} <= kept_rows
    removed_s = thin_cases(L, *lengths, cb.state_weights, "fit")
    assert removed_s == removed
    err = np.abs(L.q_values(probe) - before).mean()
    err_keep = np.abs(M.q_values(probe) - before).mean()
    assert err < err_keep
    with pytest.raises(ValueError, match="thin"):
        thin_cases(L, *lengths, cb.state_weights, "off")


def test_config_rejects_an_unknown_thin_mode():
    with pytest.raises(ValueError, match="thin"):
        CaseBasedConfig(thin="merge")


def test_refit_keeps_the_function_through_a_change_of_the_weights():
    from navbot.learners.case_thinning import function_at_centres, refit_values

    a, b = _run(PLAN, steps=1500), _run(PLAN, steps=1500)
    probe = a.cases.S[: a.cases.n : 5].copy()
    before = a.q_values(probe)
    w = np.array([2.0, 0.5, 1.0, 1.0])
    snap = function_at_centres(a)
    a.cases.set_state_weights(w)
    b.cases.set_state_weights(w)
    refit_values(a, snap)
    assert (
        np.abs(a.q_values(probe) - before).mean() < 0.5 * np.abs(b.q_values(probe) - before).mean()
    )
    # the config turns it on at the learner's own adaptations, deterministically
    c, d = (
        _run({**PLAN, "learn_weights": True, "refit": True}),
        _run({**PLAN, "learn_weights": True, "refit": True}),
    )
    assert np.array_equal(c.cases.Q[: c.cases.n], d.cases.Q[: d.cases.n])


def test_thinning_keeps_the_rows_the_waiting_refine_and_the_replay_budget_hold():
    # refine_q and the budget's snapshot are rows per case: a thinning keeps the kept ones
    cfg = {**PLAN, "thin": "keep", "refine_at": 300, "refine": 0.7, "refine_stand": 0.01,
           "replay_budget": 100, "replay_min": 1}  # fmt: skip
    L = _run(cfg, steps=900)
    assert not [h for h in L.density.history if h["removed"] > 0]
    n = L.cases.n
    L._refine_q, L._refine_at = L.cases.Q[:n].copy(), 10**9  # a refine still waiting
    kept_rows = L.cases.Q[:n].copy()
    walk4(cfg, 300, seed=1, learner=L)  # the guard widens at 1000 steps and thins
    assert [h for h in L.density.history if h["removed"] > 0], "no thinning happened"
    assert len(L._refine_q) <= L.cases.n and L.budget.snap.shape[0] <= L.cases.n
    # each kept row is a row of the waiting values (from before the thinning)
    assert all(np.any(np.all(kept_rows == row, axis=1)) for row in L._refine_q)
