"""replay_bonus: Dyna-Q+ optimism for the actions the policy stopped taking (issue 11)."""

import numpy as np
import pytest
from drivers import car_learner, drive

BASE = {"preset": "planning", "value_average": 0.0}


def stale(L):
    """Transitions remembered since each (case, grid action) was last taken, (n, N)."""
    mem, n, N = L.memory, L.cases.n, L.n_actions
    newest = mem.stamp[: n * N * mem.memory].reshape(n, N, mem.memory).max(axis=2)
    return int(mem.meta[0]["clock"]) - newest


def test_the_bonus_raises_the_values_of_stale_actions_and_repeats_bit_for_bit():
    runs = {}
    for bonus in (0.0, 0.01, 0.01):
        w, L = car_learner({**BASE, "replay_bonus": bonus}, seed=4)
        drive(w, L, 800, seed=4)
        runs.setdefault(bonus, []).append(L)
    plain, (a, b) = runs[0.0][0], runs[0.01]
    np.testing.assert_array_equal(a.cases.Q[: a.cases.n], b.cases.Q[: b.cases.n])
    n = min(plain.cases.n, a.cases.n)
    gain = a.cases.Q[:n] - plain.cases.Q[:n]
    old = stale(a)[:n] > 500
    assert old.any() and (~old).any()
    # optimism where the policy has not gone for long, more than where it just went
    assert gain[old].mean() > 0.0 and gain[old].mean() > gain[~old].mean()


def test_a_zero_bonus_is_the_learner_without_it():
    w, A = car_learner(BASE, seed=5)
    drive(w, A, 600, seed=5)
    w, B = car_learner({**BASE, "replay_bonus": 0.0}, seed=5)
    drive(w, B, 600, seed=5)
    np.testing.assert_array_equal(A.cases.Q[: A.cases.n], B.cases.Q[: B.cases.n])


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_replay_bonus_validation_names_the_field(bad):
    with pytest.raises(ValueError, match="replay_bonus"):
        car_learner({**BASE, "replay_bonus": bad})
