"""The case base: spatial index against brute force, kernels, growth, cap and eviction."""

import numpy as np
import pytest

from navbot.learners.casebase import CaseBase, gaussian_weights


def make(d=2, index="grid", **kw):
    args = dict(tau_s=0.1, delta_s=0.03, sigma_s=0.05)
    args.update(kw)
    return CaseBase(np.zeros(d), np.ones(d), 3, index=index, **args)


@pytest.mark.parametrize("d,cell", [(1, 0.0), (2, 0.0), (2, 0.5), (3, 3.0), (8, 0.0)])
def test_grid_index_finds_exactly_the_cases_within_tau(d, cell):
    rng = np.random.default_rng(d)
    n = 3000
    # clustered points, so the high-dimensional case has neighbours at all
    centres = rng.random((20, d))
    pts = np.clip(centres[rng.integers(20, size=n)] + rng.normal(0, 0.05, (n, d)), 0, 1)
    grid = make(d, "grid", index_cell=cell, tau_s=0.15)
    grid.add_cases(pts, np.zeros((n, 3)))
    total = 0
    for q in np.vstack([pts[:40] + 0.01, rng.random((40, d))]):
        ids, dist = grid.neighbours(q)
        true = np.sqrt(np.sum((pts - q) ** 2, axis=1))
        expected = np.flatnonzero(true < 0.15)
        np.testing.assert_array_equal(ids, expected)
        np.testing.assert_allclose(dist, true[expected], rtol=1e-12)
        total += len(ids)
    assert total > 100  # the test saw real neighbourhoods


@pytest.mark.parametrize("tau", [0.02, 0.03, 0.05])
def test_active_sets_of_every_size_come_sorted_by_id(tau):
    """The query sorts its active set by rank up to 64 cases, by quicksort above:
    both give the ids in order with their own distances (tau 0.02 / 0.03 / 0.05: about
    25 / 57 / 157 cases active)."""
    rng = np.random.default_rng(3)
    pts = rng.random((20000, 2))
    cb = make(2, tau_s=tau, delta_s=0.001, sigma_s=tau)
    cb.add_cases(pts, np.zeros((20000, 3)))
    sizes = []
    for q in rng.uniform(0.1, 0.9, (20, 2)):
        ids, dist = cb.neighbours(q)
        true = np.sqrt(np.sum((pts - q) ** 2, axis=1))
        expected = np.flatnonzero(true < tau)
        np.testing.assert_array_equal(ids, expected)
        np.testing.assert_allclose(dist, true[expected], rtol=1e-12)
        sizes.append(len(ids))
    assert (np.median(sizes) > 64) == (tau == 0.05)


@pytest.mark.parametrize("index", ["grid", "brute"])
def test_max_active_keeps_the_nearest_cases_sorted_by_id(index):
    rng = np.random.default_rng(7)
    pts = rng.random((4000, 3))
    cb = make(3, index, tau_s=0.2, delta_s=0.05, max_active=16)
    cb.add_cases(pts, np.zeros((4000, 3)))
    sizes = set()
    for q in rng.random((40, 3)):
        ids, dist = cb.neighbours(q)
        true = np.sqrt(np.sum((pts - q) ** 2, axis=1))
        within = np.flatnonzero(true < 0.2)
        expected = np.sort(within[np.argsort(true[within], kind="stable")[:16]])
        np.testing.assert_array_equal(ids, expected)
        np.testing.assert_allclose(dist, true[expected], rtol=1e-12)
        sizes.add(len(within) > 16)
    assert sizes == {True}  # every query had more than 16 within tau_s


def test_brute_and_grid_agree_and_weights_are_normalized():
    rng = np.random.default_rng(1)
    pts = rng.random((500, 2))
    a, b = make(2, "grid"), make(2, "brute")
    a.add_cases(pts, np.zeros((500, 3)))
    b.add_cases(pts, np.zeros((500, 3)))
    for q in rng.random((30, 2)):
        ia, wa = a.activation(q)
        ib, wb = b.activation(q)
        np.testing.assert_array_equal(ia, ib)
        np.testing.assert_array_equal(wa, wb)
        if len(ia):
            assert abs(wa.sum() - 1.0) < 1e-12
            d2 = np.sum((pts[ia] - q) ** 2, axis=1)
            np.testing.assert_allclose(wa, gaussian_weights(d2, 0.05), rtol=1e-10)


def test_range_normalized_weighted_distance():
    cb = CaseBase(
        np.array([-1.2, -0.07]), np.array([0.5, 0.07]), 3, 0.1, 0.03, 0.05, weights=[4.0, 1.0]
    )
    cb.add_cases(np.array([[0.0, 0.0]]), np.zeros((1, 3)))
    # 0.017 in x is 0.01 of the range, weighted by sqrt(4): distance 0.02
    ids, d = cb.neighbours([0.017, 0.0])
    assert ids.tolist() == [0] and abs(d[0] - 0.02) < 1e-12
    ids, d = cb.neighbours([0.0, 0.0014])
    assert abs(d[0] - 0.01) < 1e-12


def test_growth_keeps_cases_and_index():
    cb = make(2)
    pts = np.random.default_rng(2).random((5000, 2))
    cb.add_cases(pts, np.arange(15000.0).reshape(5000, 3))
    assert cb.n == 5000 and cb.capacity >= 5000
    ids, _ = cb.neighbours(pts[4321])
    assert 4321 in ids.tolist()
    np.testing.assert_array_equal(cb.Q[4321], [12963.0, 12964.0, 12965.0])


def test_cap_with_lru_eviction_replaces_least_recently_activated():
    cb = make(1, max_cases=3)
    cb.add_cases(np.array([[0.1], [0.5], [0.9]]), np.zeros((3, 3)))
    cb.last[:3] = [5, 2, 7]  # case 1 was activated longest ago
    slots = cb.add_cases(np.array([[0.3]]), np.ones((1, 3)))
    assert slots.tolist() == [1] and cb.n == 3 and cb.counters()["evicted"] == 1
    assert cb.neighbours([0.5])[0].tolist() == []
    assert cb.neighbours([0.3])[0].tolist() == [1]


def test_cap_without_eviction_refuses():
    cb = make(1, max_cases=2, eviction="none")
    slots = cb.add_cases(np.array([[0.1], [0.5], [0.9]]), np.zeros((3, 3)))
    assert slots.tolist() == [0, 1, -1] and cb.n == 2


def test_state_round_trip():
    cb = make(2)
    pts = np.random.default_rng(3).random((300, 2))
    cb.add_cases(pts, np.random.default_rng(4).random((300, 3)))
    other = make(2)
    other.set_state(cb.get_state())
    for q in pts[:20]:
        np.testing.assert_array_equal(cb.activation(q)[1], other.activation(q)[1])
    np.testing.assert_array_equal(other.Q[:300], cb.Q[:300])


@pytest.mark.parametrize(
    "kw,word",
    [
        (dict(tau_s=0.0), "tau_s"),
        (dict(tau_s=0.1, delta_s=0.2), "Delta_s"),
        (dict(sigma_s=-1.0), "sigma_s"),
        (dict(index="kd"), "index"),
        (dict(eviction="fifo"), "eviction"),
        (dict(max_cases=-1), "max_cases"),
        (dict(max_active=-2), "max_active"),
    ],
)
def test_bad_parameters_name_the_value(kw, word):
    with pytest.raises(ValueError, match=word):
        make(2, **kw)


def test_add_cases_validates():
    cb = make(2)
    with pytest.raises(ValueError, match="states"):
        cb.add_cases(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        cb.add_cases(np.array([[np.nan, 0.0]]), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="q"):
        cb.add_cases(np.zeros((2, 2)), np.zeros((2, 4)))
