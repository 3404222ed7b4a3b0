"""Case-based Sarsa(lambda): traces, the on-policy next action, rho mixing, persistence."""

from __future__ import annotations

import numpy as np
import pytest

from navbot.evaluation import evaluate_policy
from navbot.experiments.loop import train_run
from navbot.io import atomic_write_npz, load_npz
from navbot.learners import make_learner
from navbot.learners.sarsa_lambda import SarsaLambda, SarsaLambdaConfig
from navbot.spaces import Box, Discrete
from navbot.worlds import MountainCar

UNIT = Box(np.zeros(2), np.ones(2))


def learner(**cfg) -> SarsaLambda:
    return SarsaLambda(UNIT, Discrete(3), SarsaLambdaConfig(**cfg), seed=0)


def with_cases(sl: SarsaLambda, cases, q, Qavg) -> SarsaLambda:
    st = sl.get_state()
    n = len(cases)
    st.update(
        cases=np.asarray(cases, float),
        q=np.asarray(q, float),
        Qavg=np.asarray(Qavg, float),
        e_q=np.zeros((n, 3)),
        e_Q=np.zeros(n),
    )
    sl.set_state(st)
    return sl


def test_rho_mixes_per_action_values_with_the_case_average():
    sl = with_cases(learner(rho=0.25), [[0.5, 0.5]], [[1.0, 2.0, 3.0]], [10.0])
    q = sl.q_values(np.array([[0.5, 0.5], [0.52, 0.5]]))
    np.testing.assert_allclose(q[0], 0.25 * np.array([1.0, 2.0, 3.0]) + 0.75 * 10.0)
    np.testing.assert_allclose(q[1], q[0])  # one active case: its weight is 1
    # two cases: eq. 5 with normalized Gaussian state weights
    sl = with_cases(
        learner(rho=0.6, state_width=0.05),
        [[0.5, 0.5], [0.56, 0.5]],
        [[1.0, 2.0, 3.0], [-4.0, 0.0, 4.0]],
        [10.0, -10.0],
    )
    s = np.array([[0.52, 0.5]])
    k = np.exp(-0.5 * (np.array([0.02, 0.04]) / 0.05) ** 2)
    w = k / k.sum()
    per = 0.6 * np.array([[1.0, 2.0, 3.0], [-4.0, 0.0, 4.0]]) + 0.4 * np.array([[10.0], [-10.0]])
    np.testing.assert_allclose(sl.q_values(s)[0], w @ per)
    # no active case: q_init
    sl = with_cases(learner(q_init=-2.0), [[0.5, 0.5]], [[1.0, 2.0, 3.0]], [10.0])
    np.testing.assert_allclose(sl.q_values(np.array([[0.9, 0.9]])), -2.0)


def test_replacing_and_accumulating_traces_decay_by_gamma_lambda():
    far = np.array([0.9, 0.9])
    for kind in ("replacing", "accumulating"):
        sl = learner(rho=0.8, gamma=0.9, lam=0.5, traces=kind, epsilon=0.0)
        s = np.array([0.2, 0.2])
        sl.learn(s, 1, -1.0, s, terminal=True)
        st = sl.get_state()
        np.testing.assert_allclose(st["e_q"][0], [0.0, 0.8, 0.0])  # rho * w * u
        assert st["e_Q"][0] == pytest.approx(0.2)  # (1 - rho) * w
        sl.learn(far, 0, -1.0, far, terminal=True)  # case 0 is not active at `far`
        st = sl.get_state()
        np.testing.assert_allclose(st["e_q"][0], [0.0, 0.8 * 0.45, 0.0])
        assert st["e_Q"][0] == pytest.approx(0.2 * 0.45)
        sl.learn(s, 1, -1.0, s, terminal=True)  # revisit
        e = sl.get_state()["e_q"][0, 1]
        expect = 0.8 if kind == "replacing" else 0.8 * 0.45**2 + 0.8
        assert e == pytest.approx(expect)
        sl.end_episode()
        st = sl.get_state()
        assert not st["e_q"].any() and not st["e_Q"].any()


def test_on_policy_next_action_is_used_and_then_acted():
    # epsilon = 1: a' is a random draw, so only remembering it can make act(s2) agree
    sl = with_cases(
        learner(epsilon=1.0, gamma=0.9, rho=1.0),
        [[0.2, 0.2], [0.6, 0.6]],
        [[-1.0, -2.0, -3.0], [-10.0, -20.0, -30.0]],
        [0.0, 0.0],
    )
    s, s2 = np.array([0.2, 0.2]), np.array([0.6, 0.6])
    seen = set()
    for _ in range(12):
        q_s = sl.q_values(s[None])[0]
        q_s2 = sl.q_values(s2[None])[0]
        a = 1
        delta = sl.learn(s, a, -1.0, s2, terminal=False)
        a2 = sl.act(s2)
        seen.add(a2)
        assert delta == pytest.approx(-1.0 + 0.9 * q_s2[a2] - q_s[a])
        assert sl.act(s2) == a2  # asked again: the same remembered action
        sl.end_episode()
    assert len(seen) > 1  # the draws did vary
    assert sl.get_state()["counters"][1] == 0  # end_episode forgot a'


def test_case_creation_density_and_interpolated_init():
    sl = learner(delta_s=0.03, tau_s=0.1)
    sl.learn(np.array([0.5, 0.5]), 0, -1.0, np.array([0.5, 0.5]), True)
    sl.learn(np.array([0.51, 0.5]), 0, -1.0, np.array([0.5, 0.5]), True)  # within delta_s
    assert sl.stats()["items"] == 1
    before = sl.q_values(np.array([[0.55, 0.5]]))
    sl.learn(np.array([0.55, 0.5]), 2, 0.0, np.array([0.55, 0.5]), True)  # new case, r = 0
    assert sl.stats()["items"] == 2
    st = sl.get_state()
    # created at the current estimate; only the action taken (2) has been updated since
    np.testing.assert_allclose(st["q"][1, :2], before[0, :2])
    assert st["q"][1, 2] != before[0, 2]


def test_bad_configs_name_the_value():
    for bad in (
        {"tau_s": 0.0},
        {"delta_s": 0.2, "tau_s": 0.1},
        {"rho": 1.5},
        {"lam": -0.1},
        {"traces": "dutch"},
        {"alpha": 2.0},
        {"action_bins": 1},
        {"state_weights": [1.0, -1.0]},
        {"normalized": "yes"},
    ):
        with pytest.raises(ValueError, match="sarsa-lambda"):
            SarsaLambdaConfig(**bad)
    world = MountainCar()
    with pytest.raises(ValueError, match="lambda_"):
        make_learner("sarsa-lambda", world.observation_space, world.action_space, {"lambda_": 1}, 0)
    with pytest.raises(ValueError, match="state_weights"):
        make_learner(
            "sarsa-lambda", world.observation_space, world.action_space, {"state_weights": [1.0]}, 0
        )
    sl = make_learner("sarsa-lambda", world.observation_space, world.action_space, {}, 0)
    with pytest.raises(ValueError, match="next_state"):
        sl.learn([0.0, 0.0], 0, -1.0, [np.inf, 0.0], False)
    with pytest.raises(ValueError, match="states"):
        sl.q_values(np.zeros(2))


def run_curve(seed: int, steps: int = 600):
    world = MountainCar()
    sl = make_learner("sarsa-lambda", world.observation_space, world.action_space, {}, seed)
    curve = train_run(world, sl, steps, 300, seed, eval_grid=5, eval_cap=100)
    return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in curve]


def test_same_seed_same_curve():
    a = run_curve(3)
    assert a == run_curve(3)
    assert a != run_curve(4)


def test_state_round_trip_continues_bit_for_bit(tmp_path):
    world = MountainCar()
    sl = make_learner("sarsa-lambda", world.observation_space, world.action_space, {}, 2)
    train_run(world, sl, 1000, 1000, 2, eval_grid=2, eval_cap=10)
    # mid-episode: traces and a remembered a' are part of the state
    world.reset(seed=8)
    a = sl.act(world.state)
    s = world.state.copy()
    s2, r, term, _, _ = world.step(a)
    sl.learn(s, a, r, s2, term)
    atomic_write_npz(tmp_path / "s.npz", **sl.get_state())
    sl2 = make_learner("sarsa-lambda", world.observation_space, world.action_space, {}, 77)
    sl2.set_state(load_npz(tmp_path / "s.npz"))

    def roll(lrn, start):
        world.reset(seed=11)
        world.set_state(start)
        out = []
        for _ in range(150):
            a = lrn.act(world.state)
            s = world.state.copy()
            s2, r, term, trunc, _ = world.step(a)
            out.append((a, lrn.learn(s, a, r, s2, term)))
            if term or trunc:
                lrn.end_episode()
                world.reset()
        return out

    assert roll(sl, s2) == roll(sl2, s2)
    starts = np.random.default_rng(1).uniform([-1.2, -0.07], [0.5, 0.07], (40, 2))
    np.testing.assert_array_equal(sl.q_values(starts), sl2.q_values(starts))


def test_continuous_actions_use_the_grid():
    world = MountainCar(continuous=True)
    sl = make_learner(
        "sarsa-lambda", world.observation_space, world.action_space, {"action_width": 0.3}, 0
    )
    train_run(world, sl, 400, 400, 0, eval_grid=3, eval_cap=20)
    acts = sl.greedy_actions(np.array([[-0.5, 0.0], [0.0, 0.03]]))
    assert acts.shape == (2, 1)
    assert set(np.round(acts[:, 0], 6)) <= {-1.0, 0.0, 1.0}


def test_mountain_car_small_budget_beats_random():
    world = MountainCar()
    sl = make_learner("sarsa-lambda", world.observation_space, world.action_space, {}, 0)
    curve = train_run(world, sl, 4000, 4000, 0, eval_grid=10, eval_cap=250)
    rng = np.random.default_rng(0)
    rand = evaluate_policy(world, lambda s: rng.integers(0, 3, len(s)), n_grid=10, cap=250)
    assert curve[-1]["mean_steps"] < 0.6 * rand.mean


def test_greedy_queries_leave_the_state_unchanged():
    world = MountainCar()
    sl = make_learner("sarsa-lambda", world.observation_space, world.action_space, {}, 0)
    train_run(world, sl, 300, 300, 0, eval_grid=2, eval_cap=10)
    before = sl.get_state()
    sl.greedy_actions(np.array([[-0.5, 0.0], [0.2, -0.03]]))
    sl.act(np.array([-0.5, 0.0]), explore=False)
    after = sl.get_state()
    for k in before:
        np.testing.assert_array_equal(before[k], after[k])
