"""HEDGER: IVH, LWR, default value, the neighbour update, determinism, persistence."""

from __future__ import annotations

import numpy as np
import pytest

from navbot.evaluation import evaluate_policy
from navbot.experiments.loop import train_run
from navbot.io import atomic_write_npz, load_npz
from navbot.learners import make_learner
from navbot.learners.hedger import GrowingIndex, Hedger, HedgerConfig
from navbot.spaces import Box, Discrete
from navbot.worlds import MountainCar

UNIT = Box(np.zeros(2), np.ones(2))


def hedger_with(points_s, q, **cfg) -> Hedger:
    """A one-action HEDGER over the unit square holding the given points."""
    h = Hedger(UNIT, Discrete(1), HedgerConfig(**cfg), seed=0)
    pts = np.concatenate([np.asarray(points_s, float), np.zeros((len(points_s), 1))], axis=1)
    state = h.get_state()
    state["points"] = pts
    state["q"] = np.asarray(q, float)
    h.set_state(state)
    return h


def grid3(c=0.5, r=0.05):
    g = np.linspace(c - r, c + r, 3)
    return np.array([(x, y) for x in g for y in g])


def linear(s):
    s = np.atleast_2d(s)
    return 1.0 + 2.0 * s[:, 0] - 3.0 * s[:, 1]


def test_lwr_is_exact_on_linear_data_inside_the_hull():
    pts = grid3()
    h = hedger_with(pts, linear(pts), k=9, min_points=5, ridge=0.0, q_default=-99.0)
    queries = np.array([[0.5, 0.5], [0.52, 0.47], [0.46, 0.54]])
    np.testing.assert_allclose(h.q_values(queries)[:, 0], linear(queries), atol=1e-9)


def test_ivh_default_outside_the_hull_but_within_reach():
    pts = grid3()
    h = hedger_with(pts, linear(pts), k=9, min_points=5, max_distance=1.0, q_default=-99.0)
    # all 9 points are within max_distance of these queries, but they lie outside the hull
    out = np.array([[0.7, 0.5], [0.5, 0.3], [0.62, 0.62]])
    np.testing.assert_array_equal(h.q_values(out)[:, 0], -99.0)
    # a corner point of the data is on the hull boundary: still inside
    assert h.q_values(pts[:1])[0, 0] != -99.0


def test_default_with_fewer_than_min_points():
    pts = grid3()[:4]
    h = hedger_with(pts, linear(pts), k=6, min_points=5, q_default=-7.5)
    np.testing.assert_array_equal(h.q_values(np.array([[0.5, 0.5]]))[:, 0], -7.5)
    # points beyond max_distance do not count
    pts = grid3(r=0.2)
    h = hedger_with(pts, linear(pts), k=9, min_points=5, max_distance=0.1, q_default=-7.5)
    np.testing.assert_array_equal(h.q_values(np.array([[0.3, 0.3]]))[:, 0], -7.5)
    # an empty learner predicts the default
    h = Hedger(UNIT, Discrete(2), HedgerConfig(q_default=-3.0), seed=0)
    np.testing.assert_array_equal(h.q_values(np.array([[0.1, 0.2]])), -3.0)


def test_update_stores_the_point_and_moves_neighbours_by_their_weights():
    pts = grid3()
    q0 = linear(pts) - 5.0  # inside the reward bounds [-100, 0] that gamma 0.99 implies
    c = dict(k=9, min_points=5, ridge=0.0, alpha=0.5, bandwidth=0.1)
    h = hedger_with(pts, q0, **c)
    s = np.array([0.5, 0.5])
    q_t = h.q_values(s[None])[0, 0]
    delta = h.learn(s, 0, -1.0, s, terminal=True)
    assert delta == pytest.approx(-1.0 - q_t)
    q_new = q_t + 0.5 * (-1.0 - q_t)
    st = h.get_state()
    assert len(st["q"]) == 10
    np.testing.assert_allclose(st["points"][-1], [0.5, 0.5, 0.0])
    assert st["q"][-1] == pytest.approx(q_new)
    kappa = np.exp(-((np.linalg.norm(pts - s, axis=1) / 0.1) ** 2))
    np.testing.assert_allclose(st["q"][:9], q0 + 0.5 * kappa * (q_new - q0), atol=1e-12)
    # the centre point, at distance 0, moved all the way alpha * (q_new - q)
    assert st["q"][4] == pytest.approx(q0[4] + 0.5 * (q_new - q0[4]))


def test_bootstrap_uses_the_best_next_action():
    h = Hedger(UNIT, Discrete(2), HedgerConfig(q_default=0.0, gamma=0.9, alpha=1.0), seed=0)
    # empty memory: every prediction is the default 0, so delta = r + 0.9 * 0 - 0
    assert h.learn(np.array([0.2, 0.2]), 1, -1.0, np.array([0.3, 0.3]), False) == -1.0
    assert h.stats()["items"] == 1


def test_growing_index_matches_brute_force():
    rng = np.random.default_rng(3)
    idx = GrowingIndex(3)
    pts = rng.random((1500, 3))
    for p in pts:
        idx.add(p)
    assert 0 < idx.n_tree < idx.n  # part tree, part buffer
    qs = rng.random((20, 3))
    d, i = idx.query(qs, 7, 0.25)
    full = np.linalg.norm(qs[:, None] - pts[None], axis=2)
    for row in range(len(qs)):
        ref = np.sort(full[row][full[row] <= 0.25])[:7]
        got = d[row][np.isfinite(d[row])]
        np.testing.assert_allclose(got, ref)
        np.testing.assert_allclose(full[row, i[row][i[row] >= 0]], got)


def test_bad_configs_name_the_value():
    for bad in (
        {"k": 0},
        {"k": 4, "min_points": 5},
        {"bandwidth": -1.0},
        {"max_distance": float("nan")},
        {"alpha": 0.0},
        {"gamma": 1.5},
        {"epsilon": -0.1},
        {"action_candidates": 1},
        {"ridge": -1e-3},
    ):
        with pytest.raises(ValueError, match="hedger"):
            HedgerConfig(**bad)
    world = MountainCar()
    with pytest.raises(ValueError, match="bandwith"):
        make_learner("hedger", world.observation_space, world.action_space, {"bandwith": 1}, 0)
    h = make_learner("hedger", world.observation_space, world.action_space, {}, 0)
    with pytest.raises(ValueError, match="state"):
        h.learn([0.0, np.nan], 0, -1.0, [0.0, 0.0], False)
    with pytest.raises(ValueError, match="action"):
        h.learn([0.0, 0.0], 3, -1.0, [0.0, 0.0], False)
    with pytest.raises(ValueError, match="states"):
        h.greedy_actions(np.zeros((4, 3)))


def small_curve(seed: int, steps: int = 400):
    world = MountainCar()
    h = make_learner("hedger", world.observation_space, world.action_space, {}, seed)
    curve = train_run(world, h, steps, 200, seed, eval_grid=5, eval_cap=60)
    return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in curve], h


def test_same_seed_same_curve_and_state():
    a, ha = small_curve(4)
    b, hb = small_curve(4)
    assert a == b
    sa, sb = ha.get_state(), hb.get_state()
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k])


def test_state_round_trip_continues_bit_for_bit(tmp_path):
    world = MountainCar()
    h = make_learner("hedger", world.observation_space, world.action_space, {}, 1)
    train_run(world, h, 500, 500, 1, eval_grid=2, eval_cap=10)
    atomic_write_npz(tmp_path / "h.npz", **h.get_state())
    h2 = make_learner("hedger", world.observation_space, world.action_space, {}, 99)
    h2.set_state(load_npz(tmp_path / "h.npz"))

    def roll(learner):
        world.reset(seed=5)
        out = []
        for _ in range(100):
            a = learner.act(world.state)
            s = world.state.copy()
            s2, r, term, trunc, _ = world.step(a)
            out.append((a, learner.learn(s, a, r, s2, term)))
            if term or trunc:
                learner.end_episode()
                world.reset()
        return out

    assert roll(h) == roll(h2)
    starts = np.random.default_rng(0).uniform([-1.2, -0.07], [0.5, 0.07], (50, 2))
    np.testing.assert_array_equal(h.q_values(starts), h2.q_values(starts))


def test_continuous_actions_search_the_box():
    world = MountainCar(continuous=True)
    h = make_learner("hedger", world.observation_space, world.action_space, {}, 0)
    train_run(world, h, 300, 300, 0, eval_grid=3, eval_cap=20)
    acts = h.greedy_actions(np.array([[-0.5, 0.0], [0.0, 0.03]]))
    assert acts.shape == (2, 1) and np.all(np.abs(acts) <= 1.0)
    assert h.q_values(np.array([[-0.5, 0.0]])).shape == (1, 9)


def test_mountain_car_small_budget_beats_random():
    # the optimistic variant learns something within a test-sized budget; the pessimistic
    # default needs ~20000 steps on Mountain-Car, then does better (see the issue notes)
    world = MountainCar()
    cfg = {"alpha": 0.5, "q_default": 0.0}
    h = make_learner("hedger", world.observation_space, world.action_space, cfg, 0)
    curve = train_run(world, h, 3000, 3000, 0, eval_grid=10, eval_cap=250)
    rng = np.random.default_rng(0)
    rand = evaluate_policy(world, lambda s: rng.integers(0, 3, len(s)), n_grid=10, cap=250)
    assert curve[-1]["mean_steps"] < 0.75 * rand.mean


def test_greedy_queries_leave_the_state_unchanged():
    _, h = small_curve(2, steps=200)
    before = h.get_state()
    h.greedy_actions(np.array([[-0.5, 0.0], [0.2, -0.03]]))
    h.act(np.array([-0.5, 0.0]), explore=False)
    h.q_values(np.array([[0.0, 0.0]]))
    after = h.get_state()
    for k in before:
        np.testing.assert_array_equal(before[k], after[k])
