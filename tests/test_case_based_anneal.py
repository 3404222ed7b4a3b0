"""A larger step size while young (alpha_start, alpha_hold, alpha_ramp): the schedule, the
learning it gives, saved and restored, validated."""

import numpy as np
import pytest
from drivers import car_learner, drive

from navbot.learners.case_based import CaseBasedConfig
from navbot.learners.case_based_anneal import EVERY, WAIT, StepAnneal

PLAN = {"preset": "planning", "replay": 4, "value_average": 0, "alpha": 0.1, "alpha_start": 0}


def walk(L, s, n):
    """``n`` fixed transitions from ``s`` (the same for every learner)."""
    for i in range(n):
        s2 = s + np.array([0.002, 0.0003 * (-1) ** (i // 7)])
        L.learn(s, i % 3, -1.0, s2, False)
        s = s2


def test_the_schedule_holds_then_falls_linearly_in_steps_of_every():
    a = StepAnneal(0.3, 0.1, 10 * EVERY, 20 * EVERY)
    assert a.alpha(0) == a.alpha(WAIT - 1) == 0.1  # the wait for a shaped reward
    assert a.alpha(WAIT) == a.alpha(10 * EVERY - 1) == 0.3
    assert a.alpha(20 * EVERY) == pytest.approx(0.2)
    assert a.alpha(20 * EVERY + EVERY - 1) == a.alpha(20 * EVERY)  # constant between changes
    assert a.alpha(30 * EVERY) == a.alpha(10**9) == 0.1
    a.at(30 * EVERY - 1)
    assert a.next == 30 * EVERY
    a.at(30 * EVERY)
    assert a.next > 10**15  # finished: never recomputed again


def test_young_steps_learn_as_alpha_then_alpha_start_then_as_alpha():
    hold = WAIT + 2 * EVERY
    w0, a = car_learner({**PLAN, "alpha_start": 0.3, "alpha_hold": hold, "alpha_ramp": 0})
    w1, b = car_learner(PLAN)
    obs, act = drive(w0, a, WAIT, seed=3, fused=False)
    drive(w1, b, WAIT, seed=3, fused=False)
    n = a.cases.n
    assert b.cases.n == n and np.array_equal(a.cases.Q[:n], b.cases.Q[:n])  # the wait
    assert a.learn_params.alpha == 0.3
    walk(a, obs, hold - WAIT)
    walk(b, obs, hold - WAIT)
    assert not np.array_equal(a.cases.Q[: a.cases.n], b.cases.Q[: b.cases.n])
    assert a.learn_params.alpha == 0.1  # the hold is over
    # from here on it learns as alpha = 0.1 does, from the same state
    w2, c = car_learner(PLAN)
    c.set_state(a.get_state())
    s = np.array([-0.6, 0.0])
    walk(a, s, 100)
    walk(c, s, 100)
    assert np.array_equal(a.cases.Q[: a.cases.n], c.cases.Q[: c.cases.n])


def test_a_learner_restored_mid_ramp_continues_on_the_schedule_bit_for_bit():
    cfg = {**PLAN, "alpha_start": 0.4, "alpha_hold": 50, "alpha_ramp": 700}
    w0, a = car_learner(cfg)
    drive(w0, a, 300, seed=3, fused=False)
    w1, b = car_learner(cfg)
    b.set_state(a.get_state())
    assert b.learn_params.alpha == a.learn_params.alpha
    assert 0.1 < a.learn_params.alpha < 0.4
    s = np.array([-0.5, 0.01])
    walk(a, s, 3 * EVERY)
    walk(b, s, 3 * EVERY)
    assert b.learn_params.alpha == a.learn_params.alpha
    assert np.array_equal(a.cases.Q[: a.cases.n], b.cases.Q[: b.cases.n])
    # off (the field default): alpha throughout
    w2, c = car_learner(PLAN)
    drive(w2, c, 300, seed=3)
    assert c.learn_params.alpha == 0.1


def test_alpha_start_is_validated():
    with pytest.raises(ValueError, match="alpha_start"):
        CaseBasedConfig(alpha_start=0.3)  # lasts no learning step
    with pytest.raises(ValueError, match="alpha_hold"):
        CaseBasedConfig(alpha_start=0.3, alpha_hold=WAIT)  # over before the wait ends
    with pytest.raises(ValueError, match="alpha_start"):
        CaseBasedConfig(alpha_start=-0.1, alpha_hold=10)
    with pytest.raises(ValueError, match="alpha_hold"):
        CaseBasedConfig(alpha_start=0.3, alpha_hold=-1)


@pytest.mark.parametrize("kind", ["shaped", "survival"])
def test_a_positive_reward_within_the_wait_never_takes_a_young_step(kind):
    cfg = {"preset": "planning", "replay": 4, "alpha_start": 0.3, "alpha_hold": 3000,
           "alpha_ramp": 5000}  # fmt: skip
    _, a = car_learner(cfg)
    _, b = car_learner({**cfg, "alpha_start": 0})
    for L in (a, b):
        s = np.array([-0.5, 0.0])
        for i in range(600):
            s2 = s + np.array([0.0015, 0.0004 * (-1) ** (i // 9)])
            # a progress-like reward (both signs from step 5) or CartPole's +1
            r = 0.2 * (-1) ** (i // 5) if kind == "shaped" else 1.0
            L.learn(s, i % 3, r, s2, False)
            assert L.learn_params.alpha == 0.1  # never alpha_start
            s = s2 if s2[0] < 0.4 else np.array([-0.5, 0.0])
        assert L.learn_params.gamma == (0.9 if kind == "shaped" else 0.99)
    n = a.cases.n
    assert n == b.cases.n and np.array_equal(a.cases.Q[:n], b.cases.Q[:n])


def test_a_shaped_reward_ends_the_young_step_and_a_restore_keeps_that():
    cfg = {**PLAN, "alpha_start": 0.3, "alpha_hold": 1000, "shaped_gamma": 0.9}
    _, a = car_learner(cfg)
    s = np.array([-0.5, 0.0])
    walk(a, s, WAIT)
    a.learn(s, 0, -1.0, s + 0.001, False)
    assert a.learn_params.alpha == 0.3  # one sign so far: young after the wait
    a.learn(s, 1, 0.5, s + 0.002, False)  # both signs: shaped_gamma switches
    assert a.learn_params.alpha == 0.1 and a.learn_params.gamma == 0.9
    walk(a, s, 2 * EVERY)
    assert a.learn_params.alpha == 0.1
    _, b = car_learner(cfg)
    b.set_state(a.get_state())
    assert b.learn_params.alpha == 0.1 and b.learn_params.gamma == 0.9
    # without shaped_gamma a positive reward (Q = 0 no longer optimistic) ends it too,
    # within EVERY steps, and a restore keeps that (from the saved reward range)
    _, c = car_learner({**cfg, "shaped_gamma": 0})
    walk(c, s, WAIT)
    c.learn(s, 0, -1.0, s + 0.001, False)
    assert c.learn_params.alpha == 0.3
    c.learn(s, 1, 0.5, s + 0.002, False)
    walk(c, s, EVERY)
    assert c.learn_params.alpha == 0.1
    _, d = car_learner({**cfg, "shaped_gamma": 0})
    d.set_state(c.get_state())
    assert d.learn_params.alpha == 0.1


def test_refine_at_shrinks_the_lengths_once_and_a_restore_keeps_them():
    cfg = {**PLAN, "refine_at": 100, "refine": 0.5}
    w0, a = car_learner(cfg)
    tau, delta, sigma = a.cases.tau_s, a.cases.delta_s, a.cases.sigma_s
    drive(w0, a, 99, seed=3, fused=False)
    assert a.cases.tau_s == tau  # not yet
    obs, act = drive(w0, a, 1, seed=4, fused=False)
    assert (a.cases.tau_s, a.cases.delta_s, a.cases.sigma_s) == (tau / 2, delta / 2, sigma / 2)
    _, b = car_learner(cfg)
    b.set_state(a.get_state())
    assert b.cases.tau_s == tau / 2  # refined once, not again
    s = np.array([-0.5, 0.01])
    walk(a, s, 3 * EVERY)
    walk(b, s, 3 * EVERY)
    assert a.cases.tau_s == b.cases.tau_s == tau / 2
    assert np.array_equal(a.cases.Q[: a.cases.n], b.cases.Q[: b.cases.n])
    # restored before refine_at: it refines when it gets there
    w2, c = car_learner(cfg)
    drive(w2, c, 50, seed=3, fused=False)
    _, d = car_learner(cfg)
    d.set_state(c.get_state())
    walk(d, s, 50)
    assert d.cases.tau_s == tau / 2


def test_refine_is_validated():
    with pytest.raises(ValueError, match="refine"):
        CaseBasedConfig(refine_at=100)  # no factor
    with pytest.raises(ValueError, match="refine"):
        CaseBasedConfig(refine=0.5)  # no step
    with pytest.raises(ValueError, match="refine"):
        CaseBasedConfig(refine_at=100, refine=1.5)


def test_a_shaped_learner_restored_past_refine_at_keeps_its_refined_lengths():
    # the restore's shaped_gamma switch applies the schedule: it must not refine again
    cfg = {**PLAN, "refine_at": 100, "refine": 0.5, "shaped_gamma": 0.9}
    _, a = car_learner(cfg)
    tau = a.cases.tau_s
    s = np.array([-0.5, 0.0])
    for i in range(150):
        s2 = s + np.array([0.0015, 0.0004 * (-1) ** (i // 9)])
        # -1 up to the refine at 100, then both signs: shaped after it
        a.learn(s, i % 3, -1.0 if i < 120 else 0.2 * (-1) ** (i // 5), s2, False)
        s = s2
    assert a.learn_params.gamma == 0.9 and a.cases.tau_s == tau / 2
    _, b = car_learner(cfg)
    b.set_state(a.get_state())
    assert (b.cases.tau_s, b.cases.delta_s, b.cases.sigma_s) == (
        a.cases.tau_s,
        a.cases.delta_s,
        a.cases.sigma_s,
    )


def test_refine_stand_waits_for_the_values_to_stand():
    # refine_at 600: the values are looked at from step 100 on, every STAND_EVERY (500)
    base = {**PLAN, "refine_at": 600, "refine": 0.5}
    tau = car_learner(base)[1].cases.tau_s
    w, a = car_learner({**base, "refine_stand": 1.0})  # any change below the values' size
    drive(w, a, 599, seed=3, fused=False)
    assert a.cases.tau_s == tau  # not before refine_at
    drive(w, a, 1, seed=4, fused=False)
    assert a.cases.tau_s == tau / 2
    w, b = car_learner({**base, "refine_stand": 1e-9})  # values still move: it waits
    drive(w, b, 2000, seed=3)
    assert b.cases.tau_s == tau and b._refine_at == 2100  # the next look
    # the same run without the wait refines at refine_at: the curves part there
    w, c = car_learner(base)
    drive(w, c, 2000, seed=3)
    assert c.cases.tau_s < tau


def test_refine_stand_restored_mid_wait_continues_bit_for_bit():
    cfg = {**PLAN, "refine_at": 600, "refine": 0.5, "refine_stand": 0.2}
    w, a = car_learner(cfg)
    drive(w, a, 1000, seed=3, fused=False)
    assert a._refine_q is not None  # between two looks
    _, b = car_learner(cfg)
    b.set_state(a.get_state())
    assert b._refine_at == a._refine_at and np.array_equal(b._refine_q, a._refine_q)
    s = np.array([-0.5, 0.01])
    for L in (a, b):
        for i in range(3000):  # a fixed walk, through the next looks
            s2 = s + np.array([0.0001 * (-1) ** (i // 50), 0.0003 * (-1) ** (i // 7)])
            L.learn(s, i % 3, -1.0, s2, False)
            s = s2
        s = np.array([-0.5, 0.01])
    assert a.cases.tau_s == b.cases.tau_s < car_learner(cfg)[1].cases.tau_s  # refined
    assert np.array_equal(a.cases.Q[: a.cases.n], b.cases.Q[: b.cases.n])
    st = a.get_state()
    assert "refine_q" not in st and st["refine_next"][0] == 0  # refined: nothing left


def test_refine_stand_is_validated():
    with pytest.raises(ValueError, match="refine_stand"):
        CaseBasedConfig(refine_stand=0.05)  # no refine_at
    with pytest.raises(ValueError, match="refine_stand"):
        CaseBasedConfig(refine_at=100, refine=0.5, refine_stand=1.5)
    cfg = {**PLAN, "refine_at": 600, "refine": 0.5, "refine_stand": 0.05}
    w, a = car_learner(cfg)
    drive(w, a, 700, seed=3, fused=False)
    st = a.get_state()
    _, b = car_learner(cfg)
    with pytest.raises(ValueError, match="refine_q"):
        b.set_state({**st, "refine_q": st["refine_q"][:, :2]})
    with pytest.raises(ValueError, match="refine_next"):
        b.set_state({**st, "refine_next": np.array([-1])})


def test_refine_never_comes_with_a_shaped_or_a_positive_reward():
    cfg = {**PLAN, "refine_at": 100, "refine": 0.5, "shaped_gamma": 0.9}
    for rewards in ((0.2, -0.2), (1.0, 1.0)):  # the arena's progress, CartPole's +1
        _, a = car_learner(cfg)
        tau = a.cases.tau_s
        s = np.array([-0.5, 0.0])
        for i in range(300):
            s2 = s + np.array([0.0015, 0.0004 * (-1) ** (i // 9)])
            a.learn(s, i % 3, rewards[(i // 5) % 2], s2, False)
            s = s2
        assert a.cases.tau_s == tau and a._refine_at == 0  # never, not later either


def test_refine_fit_keeps_the_greedy_function_through_the_refine():
    base = {**PLAN, "refine_at": 1000, "refine": 0.6}
    err = {}
    for fit in (False, True):
        w, a = car_learner({**base, "refine_fit": fit})
        drive(w, a, 999, seed=3, fused=False)
        S = a.cases.S[: a.cases.n].copy()
        before = a.q_values(S)
        drive(w, a, 1, seed=4, fused=False)
        assert a.cases.tau_s < car_learner(base)[1].cases.tau_s  # refined
        err[fit] = np.abs(a.q_values(S) - before).mean()
    assert err[True] < 0.5 * err[False]
