"""The replay budget (replay_budget): the tick's replays follow the values' drift, within
the config's bounds; deterministic, saved and restored; off by default."""

import numpy as np
import pytest
from drivers import car_learner, drive

from navbot.learners.case_based import CaseBasedConfig
from navbot.learners.replay_budget import ReplayBudget

PLAN = {"preset": "planning", "replay": 12, "replay_budget": 200, "replay_min": 1,
        "replay_settle": 0.5}  # fmt: skip


def test_the_budget_falls_as_the_values_settle_and_the_tick_spends_it():
    w, L = car_learner(PLAN)
    drive(w, L, 3000, seed=3)
    B = L.budget
    assert 1 <= B.replays < 12 and B.level < B.peak
    assert L.stats()["replay_budget"] == B.replays == L.plan_params.replay
    # the fused tick spends exactly the budget's count (no recent replays in the preset)
    left = B.countdown - 1  # ticks before the next decision
    r0 = L.memory.counters()["replays"]
    drive(w, L, left, seed=4)
    assert L.memory.counters()["replays"] - r0 == left * B.replays


def test_moving_values_bring_the_full_budget_back():
    w, L = car_learner(PLAN)
    drive(w, L, 3000, seed=3)
    low = L.budget.replays
    assert low < 12
    # values that move again (a changed world would): the next window sees a large drift
    drive(w, L, L.budget.countdown - 1, seed=4)  # the next tick decides
    rng = np.random.default_rng(0)
    n = L.cases.n
    L.budget.snap[:n] += rng.normal(0.0, 1.0, L.budget.snap[:n].shape) * np.abs(L.budget.snap[:n])
    drive(w, L, 1, seed=5)
    assert L.budget.replays == 12 and L.plan_params.replay == 12


def test_a_restored_budget_continues_bit_for_bit():
    w0, A = car_learner(PLAN)
    drive(w0, A, 1700, seed=3)
    w1, B = car_learner(PLAN)
    B.set_state(A.get_state())
    assert B.budget.replays == A.budget.replays == B.plan_params.replay
    drive(w0, A, 900, seed=8)
    drive(w1, B, 900, seed=8)
    n = A.cases.n
    assert B.cases.n == n and np.array_equal(A.cases.Q[:n], B.cases.Q[:n])
    assert A.budget.get_state()["meta"].tolist() == B.budget.get_state()["meta"].tolist()
    # saved without a budget: a learner with one starts over at the full budget
    st = {k: v for k, v in A.get_state().items() if not k.startswith("budget_")}
    B.set_state(st)
    assert B.budget.replays == 12 and B.budget.level == -1.0


def test_bad_budgets_are_refused():
    with pytest.raises(ValueError, match="replay_min"):
        CaseBasedConfig(**{**PLAN, "replay_min": 13})
    with pytest.raises(ValueError, match="replay_settle"):
        CaseBasedConfig(**{**PLAN, "replay_settle": 0.0})
    with pytest.raises(ValueError, match="replay budget"):
        ReplayBudget(0, 1, 12, 0.5)
    w, L = car_learner(PLAN)
    drive(w, L, 500, seed=3)
    st = L.get_state()
    for key, bad in (
        ("budget_meta", np.array([1, 99, 0])),
        ("budget_drift", np.array([np.nan, 1.0])),
    ):
        with pytest.raises(ValueError, match="replay budget"):
            L.set_state({**st, key: bad})


def test_off_by_default():
    w, L = car_learner({"preset": "planning"})
    drive(w, L, 300, seed=3)
    assert L.budget is None and "replay_budget" not in L.stats()
    assert not any(k.startswith("budget_") for k in L.get_state())
    assert L.plan_params.replay == 30


# -- the step that falls as the greedy policy stands (alpha_agree) ----------------------
AGREE = {"preset": "planning", "replay": 4, "alpha_agree": 256, "alpha_flips": 1.0,
         "alpha_floor": 0.2}  # fmt: skip


def test_the_step_follows_the_greedy_policys_flip_rate():
    w, L = car_learner(AGREE)
    drive(w, L, 256 * 6, seed=3)
    A = L.agree
    assert 0.0 <= A.level <= 1.0 and A.actions.size == 256
    assert A.factor == max(0.2, A.level) < 1.0  # not every greedy action flips
    assert L.learn_params.alpha == pytest.approx(0.1 * A.factor)
    # a policy that changes everywhere brings the full step back: the next window's end
    # compares against actions no greedy policy gives
    drive(w, L, 256 - A.t - 1, seed=4)
    A.actions[:] = L.n_actions  # an action outside the grid: every state "flips"
    level, factor = A.level, A.factor
    drive(w, L, 1, seed=5)
    assert A.level == pytest.approx(0.5 * level + 0.5) and A.factor > factor
    assert L.learn_params.alpha == pytest.approx(0.1 * A.factor)


def test_a_restored_agreement_continues_bit_for_bit():
    w0, A = car_learner(AGREE)
    drive(w0, A, 900, seed=3)
    w1, B = car_learner(AGREE)
    B.set_state(A.get_state())
    assert B.learn_params.alpha == A.learn_params.alpha
    drive(w0, A, 700, seed=8)
    drive(w1, B, 700, seed=8)
    n = A.cases.n
    assert B.cases.n == n and np.array_equal(A.cases.Q[:n], B.cases.Q[:n])
    assert B.agree.factor == A.agree.factor and B.learn_params.alpha == A.learn_params.alpha
    st = A.get_state()
    with pytest.raises(ValueError, match="policy agreement"):
        B.set_state({**st, "agree_actions": st["agree_actions"][:-1]})
    with pytest.raises(ValueError, match="alpha_agree"):
        CaseBasedConfig(**{**AGREE, "alpha_agree": 100})


def test_the_recent_replays_come_back_with_the_budget_and_restore_alike():
    # the cap on the recent replays is the config's, not the one an earlier low budget cut
    cfg = {**PLAN, "replay_recent": 6}
    w, L = car_learner(cfg)
    drive(w, L, 3000, seed=3)
    assert L.budget.replays < 6 and L.plan_params.recent == L.budget.replays
    w1, R = car_learner(cfg)
    R.set_state(L.get_state())
    assert R.plan_params == L.plan_params
    L.budget.replays = 12
    L._set_replays()
    assert L.plan_params.recent == 6 and L.plan_params.replay == 12
