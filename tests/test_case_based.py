"""The case-based learner: interpolation, initialization, updates, FRBA, persistence."""

import itertools

import numpy as np
import pytest

from navbot.evaluation import evaluate_policy
from navbot.experiments.loop import train_run
from navbot.learners import make_learner
from navbot.learners.casebase import gaussian_weights
from navbot.spaces import Box, Discrete
from navbot.worlds import make_world

BOX2 = Box(np.zeros(2), np.ones(2))
ACT3 = Discrete(3, (-1.0, 0.0, 1.0))


def learner(config=None, obs=BOX2, act=ACT3, seed=0):
    return make_learner("case-based", obs, act, config or {}, seed=seed)


def filled(config=None, n=400, seed=0, **kw):
    """A learner with random cases and random values."""
    L = learner(config, **kw)
    rng = np.random.default_rng(seed)
    L.cases.add_cases(rng.random((n, L.observation_space.dim)), rng.normal(-5, 2, (n, L.n_actions)))
    return L


def reference_q(L, s):
    """Eq. 5 with rho = 1, straight from the definitions (numpy, brute force)."""
    cb = L.cases
    n = cb.n
    d2 = np.sum(((cb.S[:n] - cb.low) * cb.factor - (s - cb.low) * cb.factor) ** 2, axis=1)
    ids = np.flatnonzero(d2 < L.cases.tau_s**2)
    w = gaussian_weights(d2[ids], L.cases.sigma_s)
    return ids, w, L.U @ (w @ cb.Q[ids])


def test_interpolation_matches_eq5_and_stays_between_the_case_values():
    L = filled()
    rng = np.random.default_rng(5)
    for s in rng.random((50, 2)):
        ids, w, q = reference_q(L, s)
        e = L.explain(s)
        np.testing.assert_array_equal(e["case_ids"], ids)
        np.testing.assert_allclose(e["weights"], w, rtol=1e-10)
        assert abs(e["weights"].sum() - 1.0) < 1e-12
        np.testing.assert_allclose(e["q"], q, rtol=1e-10)
        np.testing.assert_allclose(L.q_values(s[None])[0], q, rtol=1e-10)
        assert np.all(e["q"] >= e["q_cases"].min() - 1e-9)
        assert np.all(e["q"] <= e["q_cases"].max() + 1e-9)
        assert e["centres"].shape == (len(ids), 2) and e["q_cases"].shape == (len(ids), 3)
        assert e["best_action"] == int(np.argmax(q))
        np.testing.assert_array_equal(e["action_grid"][:, 0], [-1.0, 0.0, 1.0])


def test_update_is_local():
    L = filled({"update": "residual", "normalize": "nlms"})
    s = np.array([0.5, 0.5])
    before = L.cases.Q[: L.cases.n].copy()
    far = np.array([[0.1, 0.1], [0.9, 0.2], [0.5, 0.75], [0.72, 0.5]])  # > 2 tau_s away
    q_far = L.q_values(far)
    L.learn(s, 2, -1.0, np.array([0.52, 0.5]), False)
    after = L.cases.Q[: L.cases.n]
    dist = np.sqrt(np.sum((L.cases.S[: L.cases.n] - s) ** 2, axis=1))
    moved = np.any(after != before, axis=1)
    assert moved.any()
    assert np.all(dist[moved] < 0.1 + 0.02 + 1e-12)  # active at s or at s' only
    near_s = dist < 0.1
    assert np.all(moved[near_s])
    np.testing.assert_array_equal(L.q_values(far), q_far)


def test_paper_initialization():
    L = learner({"sigma_a": 0.3, "init": "paper"})
    s = np.array([0.3, 0.6])
    L.learn(s, 0, -1.0, s, True)
    assert L.cases.n == 1
    # a one-case learner with terminal transition: q_new = R_new * u(a), then one update
    u = gaussian_weights((L.grid[:, 0] - L.grid[0, 0]) ** 2, 0.3)
    q_new = -1.0 * u
    qsa = u @ q_new
    delta = -1.0 - qsa
    expected = q_new + 0.3 * delta * u / np.sum(u**2)
    np.testing.assert_allclose(L.cases.Q[0], expected, rtol=1e-12)
    # a second state within Delta_s does not create a case; one outside does
    L.learn(s + 0.02, 1, -1.0, s, True)
    assert L.cases.n == 1
    L.learn(s + 0.05, 1, -1.0, s, True)
    assert L.cases.n == 2


def test_interpolate_and_constant_initializations():
    L = filled({"init": "interpolate", "delta_s": 0.001}, n=200)
    s = np.array([0.41, 0.37])
    ids, w, _ = reference_q(L, s)
    qbar = w @ L.cases.Q[ids]
    n = L.cases.n
    L.learn(s, 1, -1.0, s, True)
    assert L.cases.n == n + 1
    # the new case starts at the interpolated value; the update moved it afterwards, so
    # check with alpha -> the values before the update through a twin without update
    M = filled({"init": "constant", "q_init": -7.0, "delta_s": 0.001, "alpha": 1e-12}, n=200)
    M.learn(s, 1, -1.0, s, True)
    np.testing.assert_allclose(M.cases.Q[n], -7.0, atol=1e-9)
    T = filled({"init": "interpolate", "delta_s": 0.001, "alpha": 1e-12}, n=200)
    T.learn(s, 1, -1.0, s, True)
    np.testing.assert_allclose(T.cases.Q[n], qbar, atol=1e-9)


def reference_update(L, s, a, r, s2, terminal):
    """The expected new case values for one transition, from reference.md section 2."""
    c = L.config
    Q = L.cases.Q[: L.cases.n].copy()
    ids, w, _ = reference_q(L, s)
    u = L.U[a]
    qsa = w @ Q[ids] @ u
    g = np.zeros_like(Q)
    g[ids] = np.outer(w, u)
    gp = np.zeros_like(Q)
    boot = 0.0
    if not terminal:
        ids2, w2, q2 = reference_q(L, s2)
        b = int(np.argmax(q2))
        boot = q2[b]
        gp[ids2] = np.outer(w2, L.U[b])
    delta = r + c.gamma * boot - qsa
    phi = {"direct": 0.0, "residual": 1.0, "baird": c.phi}[c.update]
    h = g - phi * c.gamma * gp
    norm = {
        "none": 1.0,
        "nlms": np.sum(g**2),
        "nlms-residual": max(np.sum(h**2), 1e-3 * np.sum(g**2)),
    }[c.normalize]
    return Q + c.alpha * delta * h / norm, delta


@pytest.mark.parametrize(
    "update,normalize",
    list(itertools.product(["direct", "residual", "baird"], ["none", "nlms", "nlms-residual"])),
)
def test_each_update_rule_on_a_hand_computed_transition(update, normalize):
    cfg = {"update": update, "normalize": normalize, "phi": 0.3, "gamma": 0.9, "alpha": 0.5}
    L = filled(cfg, n=600)
    s = L.cases.S[10] + 0.001  # within Delta_s of case 10: no new case
    s2 = s + np.array([0.03, -0.02])
    expected, delta = reference_update(L, s, 2, -1.0, s2, False)
    got = L.learn(s, 2, -1.0, s2, False)
    assert abs(got - delta) < 1e-10
    np.testing.assert_allclose(L.cases.Q[: L.cases.n], expected, rtol=1e-10, atol=1e-12)
    # terminal: no bootstrap, all rules reduce to the direct one
    expected, delta = reference_update(L, s, 0, -1.0, s2, True)
    assert abs(L.learn(s, 0, -1.0, s2, True) - delta) < 1e-10
    np.testing.assert_allclose(L.cases.Q[: L.cases.n], expected, rtol=1e-10, atol=1e-12)


def test_single_case_direct_update_by_hand():
    L = learner({"normalize": "none", "alpha": 0.5, "sigma_a": 0.01, "init": "constant"})
    s = np.array([0.5, 0.5])
    L.learn(s, 1, -1.0, s, True)  # creates the case at 0 and updates action 1
    # one-hot action weights (sigma_a tiny): q_1 = 0 + 0.5 * (-1 - 0) = -0.5
    np.testing.assert_allclose(L.cases.Q[0], [0.0, -0.5, 0.0], atol=1e-12)
    # residual gradient with s' = s, gamma = 1, bootstrapping on b = argmax = action 0:
    # delta = -1 + 0 - (-0.5) = -0.5; dq_1 = 0.5 * -0.5 * 1 = -0.25, dq_0 = +0.25
    R = learner({"normalize": "none", "alpha": 0.5, "sigma_a": 0.01, "init": "constant",
                 "update": "residual", "gamma": 1.0})  # fmt: skip
    R.learn(s, 1, -1.0, s, True)
    R.learn(s, 1, -1.0, s, False)
    np.testing.assert_allclose(R.cases.Q[0], [0.25, -0.75, 0.0], atol=1e-12)


def _nw(L, points, qbar):
    """Q(s, a) = sum_j u_j(a) qbar_j for many normalized actions at once."""
    d2 = np.sum((points[:, None, :] - L.grid[None]) ** 2, axis=2)
    u = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / (2 * L.config.sigma_a**2))
    return (u / u.sum(axis=1, keepdims=True)) @ qbar


def _brute_best(L, s, fine_points):
    e = L.explain(s)
    qbar = e["weights"] @ e["q_cases"]
    an = (np.atleast_1d(e["best_action"]) - L.a_low) / L.a_span
    return _nw(L, an[None], qbar)[0], _nw(L, fine_points, qbar).max(), e["q"].max()


@pytest.mark.parametrize("k,bins,fine", [(1, 7, 4001), (2, 5, 201)])
def test_continuous_argmax_matches_brute_force_search(k, bins, fine):
    act = Box(-np.ones(k), np.ones(k))
    rng = np.random.default_rng(k)
    L = learner({"action_bins": bins, "sigma_a": 0.15, "frba_iters": 30}, act=act)
    n = 300
    states = rng.random((n, 2))
    # values smooth in the action: a random concave bump per case
    peaks = rng.random((n, k))
    q = -np.sum((L.grid[None] - peaks[:, None]) ** 2, axis=2) * rng.uniform(1, 5, (n, 1))
    L.cases.add_cases(states, q)
    fine_points = np.array(list(itertools.product(*[np.linspace(0, 1, fine)] * k)))
    gains = []
    for s in rng.random((15, 2)):
        got, brute, grid_best = _brute_best(L, s, fine_points)
        scale = np.ptp(L.explain(s)["q"]) + 1e-12
        assert got >= grid_best - 1e-12
        assert got >= brute - 1e-4 * scale
        gains.append(got - grid_best)
    assert max(gains) > 0  # refinement actually moved off the grid somewhere


def test_get_state_set_state_continues_bit_for_bit(tmp_path):
    from navbot.io import atomic_write_npz, load_npz

    world = make_world("mountain-car")
    A = learner(seed=3, obs=world.observation_space, act=world.action_space)
    obs, _ = world.reset(seed=1)

    def run(L, obs, n, world):
        trace = []
        for _ in range(n):
            a = L.act(obs)
            nxt, r, te, tr, _ = world.step(a)
            trace.append((a, L.learn(obs, a, r, nxt, te)))
            obs = nxt if not (te or tr) else world.reset()[0]
        return obs, trace

    obs, _ = run(A, obs, 3000, world)
    atomic_write_npz(tmp_path / "l.npz", **A.get_state())
    B = learner(seed=99, obs=world.observation_space, act=world.action_space)
    B.set_state(load_npz(tmp_path / "l.npz"))
    wa, wb = make_world("mountain-car"), make_world("mountain-car")
    oa, _ = wa.reset(seed=5)
    ob, _ = wb.reset(seed=5)
    _, ta = run(A, oa, 2000, wa)
    _, tb = run(B, ob, 2000, wb)
    assert ta == tb
    n = A.cases.n
    assert n == B.cases.n
    np.testing.assert_array_equal(A.cases.Q[:n], B.cases.Q[:n])
    assert A.stats()["updates"] == B.stats()["updates"] == 5000


@pytest.mark.parametrize(
    "cfg,word",
    [
        ({"tau_s": 0.0}, "tau_s"),
        ({"tau_s": -1.0}, "tau_s"),
        ({"delta_s": 0.2}, "delta_s"),
        ({"sigma_s": 0}, "sigma_s"),
        ({"alpha": 0}, "alpha"),
        ({"gamma": 1.5}, "gamma"),
        ({"update": "sarsa"}, "update"),
        ({"normalize": "yes"}, "normalize"),
        ({"init": "zero"}, "init"),
        ({"epsilon": -0.1}, "epsilon"),
        ({"action_bins": 1}, "action_bins"),
        ({"state_weights": [1.0, -1.0]}, "state_weights"),
        ({"state_weights": [1.0]}, "state_weights"),
        ({"tau": 0.1}, "unknown key"),
        ({"alpha": float("nan")}, "alpha"),
    ],
)
def test_bad_configs_raise(cfg, word):
    with pytest.raises(ValueError, match=word):
        learner(cfg)


def test_bad_inputs_raise():
    L = filled()
    with pytest.raises(ValueError, match="state"):
        L.act([0.5])
    with pytest.raises(ValueError, match="finite"):
        L.act(np.array([np.nan, 0.5]))
    with pytest.raises(ValueError, match="next_state"):
        L.learn(np.array([0.5, 0.5]), 0, -1.0, np.array([np.inf, 0.5]), False)
    with pytest.raises(ValueError, match="action"):
        L.learn(np.array([0.5, 0.5]), 3, -1.0, np.array([0.5, 0.5]), False)
    with pytest.raises(ValueError, match="reward"):
        L.learn(np.array([0.5, 0.5]), 0, float("nan"), np.array([0.5, 0.5]), False)
    with pytest.raises(ValueError, match="states"):
        L.greedy_actions(np.zeros((4, 3)))


def test_act_batch_and_determinism():
    L1, L2 = filled(seed=1), filled(seed=1)
    states = np.random.default_rng(0).random((64, 2))
    a1, a2 = L1.act_batch(states), L2.act_batch(states)
    assert a1.shape == (64,) and a1.dtype == np.int64
    np.testing.assert_array_equal(a1, a2)
    g = L1.greedy_actions(states)
    np.testing.assert_array_equal(g, np.argmax(L1.q_values(states), axis=1))
    C = filled(act=Box(-np.ones(2), np.ones(2)), config={"action_bins": 3})
    out = C.act_batch(states)
    assert out.shape == (64, 2) and np.all(np.abs(out) <= 1)


def test_mountain_car_small_budget_beats_random():
    world = make_world("mountain-car")
    L = learner(seed=0, obs=world.observation_space, act=world.action_space)
    rng = np.random.default_rng(0)
    random_policy = evaluate_policy(world, lambda s: rng.integers(3, size=len(s)), n_grid=20)
    curve = train_run(world, L, 30_000, 30_000, seed=0, eval_grid=20)
    assert random_policy.mean > 250
    assert curve[-1]["mean_steps"] < 150, curve[-1]
    assert L.stats()["items"] > 100 and L.stats()["bytes"] > 0


def test_alpha_decay_scales_the_step_harmonically():
    L = filled({"alpha": 0.5, "alpha_decay": 2.0, "update": "direct"}, n=600)
    s = L.cases.S[10] + 0.001
    s2 = s + np.array([0.03, -0.02])
    L.learn(s, 2, -1.0, s2, False)  # update 0: full step
    # update 1: alpha / (1 + 1 / 2), which a twin without decay reproduces
    M = filled({"alpha": 0.5 / 1.5, "update": "direct"}, n=600)
    M.cases.Q[: M.cases.n] = L.cases.Q[: L.cases.n]
    L.learn(s, 1, -1.0, s2, False)
    M.learn(s, 1, -1.0, s2, False)
    np.testing.assert_allclose(L.cases.Q[: L.cases.n], M.cases.Q[: M.cases.n], rtol=1e-12)


def test_capped_learner_evicts_and_keeps_learning():
    world = make_world("mountain-car")
    L = learner({"max_cases": 60}, obs=world.observation_space, act=world.action_space)
    obs, _ = world.reset(seed=2)
    for _ in range(4000):
        a = L.act(obs)
        nxt, r, te, tr, _ = world.step(a)
        L.learn(obs, a, r, nxt, te)
        obs = nxt if not (te or tr) else world.reset()[0]
    st = L.stats()
    assert st["items"] == 60 and st["capacity"] == 60
    assert st["evicted"] > 0 and st["inserted"] == 60 + st["evicted"]
    assert np.all(np.isfinite(L.cases.Q[:60]))
    # the index still finds exactly the stored cases after evictions
    for s in L.cases.S[:60:7]:
        ids, _ = L.cases.neighbours(s)
        z = (L.cases.S[:60] - L.cases.low) * L.cases.factor
        zs = (s - L.cases.low) * L.cases.factor
        expected = np.flatnonzero(np.sum((z - zs) ** 2, axis=1) < L.cases.tau_s**2)
        np.testing.assert_array_equal(ids, expected)


@pytest.mark.parametrize("world", ["mountain-car", "mountain-car-continuous"])
def test_fused_tick_equals_learn_then_act(world):
    """learn_act = learn + act: same actions, same values, same random draws."""
    w = make_world(world)
    cfg = {"epsilon": 0.2, "noise_std": 0.1, "action_bins": 3}
    A = make_learner("case-based", w.observation_space, w.action_space, cfg, seed=4)
    B = make_learner("case-based", w.observation_space, w.action_space, cfg, seed=4)
    obs, _ = w.reset(seed=1)
    a_a = A.act(obs)
    a_b = B.act(obs)
    for _ in range(600):
        nxt, r, term, trunc, _ = w.step(a_a)
        if term or trunc:
            A.learn(obs, a_a, r, nxt, term)
            B.learn(obs, a_b, r, nxt, term)
            obs, _ = w.reset()
            a_a, a_b = A.act(obs), B.act(obs)
            continue
        a_a = A.learn_act(obs, a_a, r, nxt)
        B.learn(obs, a_b, r, nxt, False)
        a_b = B.act(nxt)
        np.testing.assert_array_equal(a_a, a_b)
        obs = nxt
    n = A.cases.n
    assert n == B.cases.n and n > 10
    np.testing.assert_array_equal(A.cases.Q[:n], B.cases.Q[:n])
    assert A.rng.random() == B.rng.random()


def test_fused_tick_rejects_a_nonfinite_next_state():
    L = filled()
    with pytest.raises(ValueError, match="next_state must be finite"):
        L.learn_act(np.full(2, 0.5), 0, -1.0, np.array([0.5, np.nan]))


def test_q_default_is_optimistic_until_a_reward_above_what_it_assumes():
    from navbot.learners.case_based_config import CaseBasedConfig

    c = CaseBasedConfig(q_default=-2.0, gamma=0.5)  # Q = -2 assumes -1 a step
    assert c.q_default_optimistic(-5.0) and c.q_default_optimistic(-1.0)
    assert not c.q_default_optimistic(-0.9)
    when = CaseBasedConfig(q_default=-2.0, gamma=0.5, epsilon=0.2, epsilon_when="pessimistic")
    assert when.epsilon_at(10, -1.0) == 0.0 and when.epsilon_at(10, -0.9) == 0.2
