"""The density rule, the budget guard and learned input weights (navbot.learners.density)."""

import numpy as np
import pytest
from drivers import walk4

from navbot.learners.case_based import CaseBasedConfig, CaseBasedLearner
from navbot.learners.density import allowed_cases, density_for, input_weights, relevance
from navbot.spaces import Box, Discrete


def test_rule_is_the_mountain_car_setting_in_2d_and_widens_with_inputs_and_smaller_budgets():
    assert density_for(2) == pytest.approx((0.1, 0.03, 0.05))
    deltas = [density_for(d)[1] for d in range(1, 11)]
    assert all(a <= b for a, b in zip(deltas, deltas[1:])) and deltas[5] > deltas[3]
    assert density_for(6, 1000)[1] > density_for(6, 4000)[1] > density_for(6, 16000)[1]
    for d in (1, 4, 8):
        tau, delta, sigma = density_for(d, 500)
        assert 0 < delta < tau and sigma == pytest.approx(tau / 2)
    assert allowed_cases(200_000, 1000) == pytest.approx(2 * allowed_cases(50_000, 1000))


@pytest.mark.parametrize(
    "args, match",
    [((0,), "dim"), ((2.5,), "dim"), ((True,), "dim"), ((3, 0), "case_budget"),
     ((3, 1.5), "case_budget")],
)  # fmt: skip
def test_rule_rejects_bad_arguments(args, match):
    with pytest.raises(ValueError, match=match):
        density_for(*args)


def test_input_weights_follow_relevance_and_extent():
    w = input_weights(np.array([0.5, 0.5, 0.5]), np.array([1.0, 1.0, 0.0]))
    assert w[2] < w[0] == pytest.approx(w[1])
    assert np.all((w >= 1 / 64) & (w <= 64))
    # without relevance, a narrow input is stretched
    w = input_weights(np.array([0.1, 0.4]), np.zeros(2))
    assert w[0] > w[1]


def test_relevance_finds_the_input_q_varies_along():
    rng = np.random.default_rng(0)
    S = rng.uniform(0, 1, size=(400, 3))
    Q = (3.0 * S[:, 0])[:, None] + np.zeros((400, 2))
    g, used = relevance(S, Q, np.zeros(3), np.ones(3), np.ones(3), tau=0.3)
    assert used > 100
    assert g[0] == pytest.approx(3.0, rel=0.05) and g[1] < 0.1 and g[2] < 0.1


def _run(config, steps=6000, seed=0, learner=None):
    return walk4(config, steps, seed, learner)


def test_auto_mode_learns_weights_that_favour_relevant_inputs():
    L = _run({})
    st = L.stats()
    w = np.array(st["state_weights"])
    assert L.density is not None and len(L.density.history) == 6
    assert min(w[0], w[1]) > max(w[2], w[3])
    assert st["tau_s"] >= density_for(4)[0]  # the guard only widens
    ex = L.explain(np.full(4, 0.5))
    assert np.array_equal(ex["state_weights"], w) and ex["tau_s"] == st["tau_s"]


def test_weights_keep_the_index_exact_and_runs_deterministic():
    L = _run({})
    M = _run({})
    assert np.array_equal(L.cases.Q[: L.cases.n], M.cases.Q[: M.cases.n])
    assert np.array_equal(L.cases.state_weights, M.cases.state_weights)
    cb = L.cases
    rng = np.random.default_rng(5)
    for s in rng.uniform(0, 1, size=(50, 4)):
        ids, _ = cb.neighbours(s)
        d2 = np.sum((cb.scale(cb.S[: cb.n]) - cb.scale(s[None])) ** 2, axis=1)
        assert np.array_equal(ids, np.flatnonzero(d2 < cb.tau_s**2))


def test_a_restored_learner_adapts_like_the_original():
    whole = _run({}, steps=5000)
    first = _run({}, steps=2500)
    st = first.get_state()
    obs = Box(np.zeros(4), np.ones(4))
    second = CaseBasedLearner(obs, Discrete(2), CaseBasedConfig(), 0)
    second.set_state(st)
    assert np.array_equal(second.cases.state_weights, first.cases.state_weights)
    # continue both from step 2500 with the same transitions
    rng = np.random.default_rng(9)
    ref = _run({}, steps=2500)
    for _ in range(2500):
        s, s2 = rng.uniform(0, 1, 4), rng.uniform(0, 1, 4)
        a = ref.act(s)
        assert second.act(s) == a
        ref.learn(s, a, 1.0, s2, False)
        second.learn(s, a, 1.0, s2, False)
    assert np.array_equal(ref.cases.state_weights, second.cases.state_weights)
    assert np.array_equal(ref.cases.Q[: ref.cases.n], second.cases.Q[: second.cases.n])
    assert whole.cases.n > 0


def test_budget_guard_widens_the_lengths_to_hold_the_budget():
    small = _run({"case_budget": 100, "learn_weights": False}, steps=6000)
    free = _run({"case_budget": 100, "adapt_density": False, "learn_weights": False}, 6000)
    assert small.cases.delta_s > free.cases.delta_s == density_for(4, 100)[1]
    assert small.cases.n < free.cases.n
    assert small.cases.n < 0.6 * free.cases.n
    # it stops widening once new cases come no faster than the allowance grows
    last = small.density.history
    assert last[-1]["delta_s"] == last[-2]["delta_s"] and last[-1]["delta_s"] <= 0.5


def test_explicit_lengths_switch_adaptation_off():
    L = _run({"tau_s": 0.2, "delta_s": 0.06, "sigma_s": 0.1}, steps=2000)
    assert L.density is None and np.array_equal(L.cases.state_weights, np.ones(4))
    # one given length: the others come from the rule, adaptation stays off
    M = CaseBasedLearner(Box(np.zeros(4), np.ones(4)), Discrete(2), CaseBasedConfig(tau_s=0.5), 0)
    assert M.density is None and M.cases.delta_s == density_for(4)[1]


@pytest.mark.parametrize(
    "config, match",
    [({"case_budget": 0}, "case_budget"), ({"learn_weights": "yes"}, "learn_weights"),
     ({"adapt_density": 1}, "adapt_density")],
)  # fmt: skip
def test_config_rejects_bad_density_settings(config, match):
    with pytest.raises(ValueError, match=match):
        CaseBasedConfig(**config)


def test_a_given_delta_above_the_rules_tau_names_both():
    with pytest.raises(ValueError, match="density rule"):
        CaseBasedLearner(Box(np.zeros(4), np.ones(4)), Discrete(2), CaseBasedConfig(delta_s=0.9), 0)


def test_case_density_shrinks_delta_by_its_dth_root_and_keeps_adaptation_on():
    for d in (2, 6):
        obs = Box(np.zeros(d), np.ones(d))
        L = CaseBasedLearner(obs, Discrete(2), CaseBasedConfig(case_density=2.25), 0)
        tau, delta, sigma = density_for(d)
        assert L.cases.delta_s == pytest.approx(delta / 2.25 ** (1 / d))
        assert (L.cases.tau_s, L.cases.sigma_s) == (tau, sigma)
        assert L.density is not None and L.density.guard
    # the planning preset's Mountain-Car lengths are exactly the measured ones
    box2 = Box(np.zeros(2), np.ones(2))
    two = CaseBasedLearner(box2, Discrete(3), CaseBasedConfig("planning"), 0)
    assert (two.cases.tau_s, two.cases.delta_s, two.cases.sigma_s) == (0.1, 0.02, 0.05)
    with pytest.raises(ValueError, match="case_density"):
        CaseBasedConfig(case_density=0)
    with pytest.raises(ValueError, match="density rule"):  # Delta_s would exceed tau_s
        CaseBasedLearner(box2, Discrete(2), CaseBasedConfig(case_density=0.01), 0)


def _explored(config: dict, reward: float, steps: int = 400) -> int:
    """How many of ``steps`` actions differ from the greedy one (2 actions, one state)."""
    L = CaseBasedLearner(Box(np.zeros(2), np.ones(2)), Discrete(2), CaseBasedConfig(**config), 3)
    s = np.full(2, 0.5)
    off = 0
    for _ in range(steps):
        a = L.act(s)
        off += a != L.act(s, explore=False)
        L.learn(s, a, reward, s, False)
    return off


def test_epsilon_decays_and_waits_for_pessimistic_defaults():
    flat = _explored({"epsilon": 0.5}, -1.0, 2000)
    decayed = _explored({"epsilon": 0.5, "epsilon_decay": 100}, -1.0, 2000)
    assert 0 < decayed < 0.5 * flat
    # Q = q_default = 0 is optimistic under -1 rewards: no epsilon; +1 rewards switch it on
    when = {"epsilon": 0.5, "epsilon_when": "pessimistic"}
    assert _explored(when, -1.0) == 0 and _explored(when, 1.0) > 50
    assert _explored({**when, "q_default": 200.0}, 1.0) == 0
    with pytest.raises(ValueError, match="epsilon_when"):
        CaseBasedConfig(epsilon_when="sometimes")
    with pytest.raises(ValueError, match="epsilon_decay"):
        CaseBasedConfig(epsilon_decay=-1.0)


def _survival_learner(config):
    obs = Box(np.zeros(4), np.ones(4))
    return CaseBasedLearner(obs, Discrete(2), CaseBasedConfig(**config), 0)


def _feed(L, rewards):
    s = np.full(4, 0.5)
    for k, r in enumerate(rewards):
        L.learn(s + 0.01 * (k % 5), k % 2, r, s + 0.01 * ((k + 1) % 5), False)


def test_survival_rewards_lengthen_the_horizon_after_the_first_updates_and_it_is_saved():
    from navbot.learners.case_based_config import SURVIVAL_AFTER

    on = {"preset": "planning", "survival_gamma": 0.995}
    L = _survival_learner(on)
    assert L.gamma == 0.99
    _feed(L, [1.0] * (SURVIVAL_AFTER - 1))
    assert L.gamma == L.learn_params.gamma == 0.99  # not decided before SURVIVAL_AFTER
    _feed(L, [1.0])
    assert L.gamma == L.learn_params.gamma == 0.995 and L.survival
    B = _survival_learner(on)
    B.set_state(L.get_state())
    assert B.gamma == B.learn_params.gamma == 0.995 and B.survival
    _feed(L, [-1.0])  # a shaped reward after all: shaped_gamma wins
    assert L.gamma == 0.9
    # one negative reward among the first updates (a cost, a shaped reward): gamma stays
    for first in ([-1.0] + [1.0] * SURVIVAL_AFTER, [0.0] * (SURVIVAL_AFTER + 1)):
        M = _survival_learner({**on, "shaped_gamma": 0.0})
        _feed(M, first)
        assert M.gamma == M.learn_params.gamma == 0.99 and not M.survival
    off = _survival_learner({"preset": "planning"})  # off by default
    _feed(off, [1.0] * (SURVIVAL_AFTER + 1))
    assert off.gamma == 0.99
    with pytest.raises(ValueError, match="survival_gamma"):
        off.set_state(L.get_state())
    with pytest.raises(ValueError, match="survival_gamma"):
        CaseBasedConfig(preset="planning", survival_gamma=1.5)


def test_frozen_weights_stand_and_are_restored():
    # a bound no update reaches: every update moves the weights and none freezes them
    free = _run({"weights_freeze": 1e-9})
    assert not free.density.frozen
    rows = free.density.history
    assert rows[-1]["weights"] != rows[-2]["weights"]
    # a bound the first update meets: it applies, then the weights stand
    L = _run({"weights_freeze": 1.0})
    assert L.density.frozen
    rows = L.density.history
    first = next(r["weights"] for r in rows if r["weights"] != [1.0] * 4)
    assert rows[-1]["weights"] == first == L.cases.state_weights.tolist()
    M = _run({"weights_freeze": 1.0}, steps=10)
    M.set_state(L.get_state())
    assert M.density.frozen
    with pytest.raises(ValueError, match="density_frozen"):
        M.set_state({**L.get_state(), "density_frozen": np.array([2])})
