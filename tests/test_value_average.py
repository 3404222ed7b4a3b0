"""The greedy policy's averaged values (value_average): learning untouched, queries pure,
saved and restored, restarted by a detected change."""

import numpy as np
import pytest
from drivers import car_learner, drive

from navbot.learners.case_based import CaseBasedConfig
from navbot.learners.value_average import EVERY

PLAN = {"preset": "planning", "replay": 4}


def probe_states():
    rng = np.random.default_rng(0)
    return np.column_stack([rng.uniform(-1.2, 0.5, 64), rng.uniform(-0.07, 0.07, 64)])


def test_learning_is_untouched_and_the_greedy_policy_reads_the_average():
    w0, raw = car_learner(PLAN)
    w1, avg = car_learner({**PLAN, "value_average": 500})
    drive(w0, raw, 1500, seed=3)
    drive(w1, avg, 1500, seed=3, probe=probe_states())  # queries on the way change nothing
    n = raw.cases.n
    assert avg.cases.n == n and np.array_equal(raw.cases.Q[:n], avg.cases.Q[:n])
    A = avg.average
    assert A.m > 0 and not np.array_equal(A.Q[: A.m], avg.cases.Q[: A.m])
    X = probe_states()
    # the greedy policy is the averaged one; the behaviour (explore=True) is the raw one's
    avg.average, saved = None, avg.average
    q_raw = avg.q_values(X)
    avg.average = saved
    assert not np.allclose(avg.q_values(X), q_raw)
    assert np.array_equal(avg.greedy_actions(X), np.argmax(avg.q_values(X), axis=1))
    assert np.array_equal(avg.q_values(X), avg.q_values(X))


def test_a_one_step_average_is_the_raw_values_at_each_averaging_step():
    w, L = car_learner({**PLAN, "value_average": 1})
    drive(w, L, EVERY * 40, seed=3)  # the 40th averaging step has just run
    n = L.cases.n
    assert np.array_equal(L.average.arrays(L.cases).Q[:n], L.cases.Q[:n])


def test_learn_act_equals_learn_then_act_without_exploring():
    cfg = {**PLAN, "value_average": 300}
    w0, a = car_learner(cfg)
    w1, b = car_learner(cfg)
    drive(w0, a, 700, seed=3)
    drive(w1, b, 700, seed=3)
    s = np.array([-0.5, 0.01])
    s2 = np.array([-0.49, 0.012])
    b.learn(s, 1, -1.0, s2, False)
    assert a.learn_act(s, 1, -1.0, s2, explore=False) == b.act(s2, explore=False)


def test_saved_and_restored_average_continues_bit_for_bit():
    cfg = {**PLAN, "value_average": 400}
    w0, a = car_learner(cfg)
    obs, _ = drive(w0, a, 900, seed=3)
    w1, b = car_learner(cfg)
    b.set_state(a.get_state())
    X = probe_states()
    assert np.array_equal(a.q_values(X), b.q_values(X))
    for L in (a, b):
        s = obs
        for _ in range(3 * EVERY):
            s2 = s + np.array([0.001, 0.0001])
            L.learn(s, 2, -1.0, s2, False)
            s = s2
    assert np.array_equal(a.q_values(X), b.q_values(X))
    # a state saved without an average restarts it from the raw values
    st = {k: v for k, v in a.get_state().items() if not k.startswith("average_")}
    w2, c = car_learner(cfg)
    c.set_state(st)
    n = c.cases.n
    assert np.array_equal(c.average.arrays(c.cases).Q[:n], c.cases.Q[:n])
    bad = a.get_state()
    bad["average_q"] = bad["average_q"][:-1]
    with pytest.raises(ValueError, match="value average is malformed"):
        c.set_state(bad)


def test_a_detected_change_restarts_the_average():
    w, L = car_learner({**PLAN, "value_average": 10**6})
    drive(w, L, 40 * EVERY, seed=3)
    n = L.cases.n
    assert not np.array_equal(L.average.Q[:n], L.cases.Q[:n])
    L.memory.spread[2] += 1.0  # as a shift would
    s = np.array([-0.5, 0.0])
    for _ in range(EVERY):
        L.learn(s, 0, -1.0, s, False)
    n = L.cases.n
    assert np.allclose(L.average.Q[:n], L.cases.Q[:n], atol=1e-12, rtol=0)


def test_value_average_is_validated():
    with pytest.raises(ValueError, match="value_average"):
        CaseBasedConfig(value_average=-1.0)
    with pytest.raises(ValueError, match="value_average"):
        car_learner({**PLAN, "value_average": 0.5})


def test_a_slot_reused_by_eviction_shows_its_new_case_raw_values():
    w, L = car_learner({**PLAN, "value_average": 5000, "max_cases": 40})
    with pytest.warns(RuntimeWarning, match="evicting"):
        drive(w, L, 60 * EVERY + EVERY // 2, seed=3)  # between two averaging steps
    A, cb = L.average, L.cases
    assert int(cb.meta[0]["evicted"]) > A.evicted  # evictions since the last step
    n = cb.n
    reused = np.any(A.S[:n] != cb.S[:n], axis=1)
    assert reused.any()
    view = A.arrays(cb)
    assert np.array_equal(view.Q[:n][reused], cb.Q[:n][reused])
    assert not np.array_equal(view.Q[:n][~reused], cb.Q[:n][~reused])  # still averaged
