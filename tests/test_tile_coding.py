"""Tile-coding Sarsa(lambda): tiles, the update, on-policy actions, agents, persistence."""

from __future__ import annotations

import json

import numpy as np
import pytest

from navbot import NavBrain
from navbot.experiments.curve_table import curve_table
from navbot.experiments.curve_table import main as curve_table_main
from navbot.experiments.loop import train_run
from navbot.experiments.runner import curve_csv_bytes
from navbot.io import atomic_write_npz, load_npz
from navbot.learners import make_learner
from navbot.learners.tile_coding import TileCodingConfig, TileCodingSarsa
from navbot.spaces import Box, Discrete
from navbot.worlds import MountainCar

UNIT = Box(np.zeros(2), np.ones(2))
OBS = {"low": [-1.2, -0.07], "high": [0.5, 0.07]}


def learner(space=UNIT, n=3, seed=0, **cfg) -> TileCodingSarsa:
    return TileCodingSarsa(space, Discrete(n), TileCodingConfig(**cfg), seed=seed)


def test_one_tile_per_tiling_with_shifted_tilings():
    # 1-D, 4 tiles, 2 tilings: tiling 1 is shifted by 1/2 tile, each has 5 tiles
    tc = learner(Box(np.zeros(1), np.ones(1)), tilings=2, tiles=4)
    assert tc.n_features == 10
    np.testing.assert_array_equal(tc.active_tiles([0.30]), [1, 5 + 1])  # 1.2, 1.2 + 0.5
    np.testing.assert_array_equal(tc.active_tiles([0.40]), [1, 5 + 2])  # 1.6, 2.1
    np.testing.assert_array_equal(tc.active_tiles([0.0]), [0, 5 + 0])
    np.testing.assert_array_equal(tc.active_tiles([1.0]), [4, 5 + 4])
    # anchor "zero": tile edges at multiples of a tile from the origin (S&B's tiles3)
    z = learner(Box(np.array([-1.0]), np.array([1.0])), tilings=2, tiles=4, anchor="zero")
    lo = learner(Box(np.array([-1.0]), np.array([1.0])), tilings=2, tiles=4)
    # tile width 0.5; tiling 0 edges at ... -0.5, 0, 0.5 in both (low = -1 is on the grid)
    np.testing.assert_array_equal(z.active_tiles([0.1]), lo.active_tiles([0.1]))
    z = learner(Box(np.array([-0.8]), np.array([1.2])), tilings=1, tiles=4, anchor="zero")
    assert z.active_tiles([-0.01])[0] != z.active_tiles([0.01])[0]  # an edge at 0
    assert z.active_tiles([0.24])[0] == z.active_tiles([0.01])[0]
    # outside the box counts as its edge
    np.testing.assert_array_equal(tc.active_tiles([7.0]), tc.active_tiles([1.0]))
    # 2-D: displacement (1, 3) by default, offsets t*(1,3)/8 mod 1 of a tile
    tc = learner(tilings=8, tiles=8)
    np.testing.assert_allclose(tc._offsets[3], [3 / 8, 9 / 8 - 1])
    ids = tc.active_tiles([0.5, 0.5])
    assert np.all(ids // 81 == np.arange(8))  # one tile in each tiling's own range
    # near states share most tiles, far ones none
    near = np.intersect1d(ids, tc.active_tiles([0.51, 0.5])).size
    far = np.intersect1d(ids, tc.active_tiles([0.9, 0.1])).size
    assert near >= 6 and far == 0


def test_q_is_the_sum_of_active_weights_and_terminal_update():
    tc = learner(tilings=4, tiles=3, alpha=0.4, q_init=-2.0)
    s = np.array([0.2, 0.7])
    np.testing.assert_allclose(tc.q_values(s[None]), [[-2.0, -2.0, -2.0]])
    delta = tc.learn(s, 1, -1.0, s, terminal=True)
    assert delta == pytest.approx(1.0)  # -1 - (-2)
    # every active weight of action 1 moves by alpha / tilings * delta
    q = tc.q_values(s[None])[0]
    np.testing.assert_allclose(q, [-2.0, -2.0 + 0.4, -2.0])
    ids = tc.active_tiles(s)
    np.testing.assert_allclose(tc.w[1, ids], -0.5 + 0.1)
    assert np.count_nonzero(tc.w != -0.5) == 4


@pytest.mark.parametrize("kind", ["accumulating", "replacing"])
def test_traces_decay_by_gamma_lambda_and_credit_earlier_tiles(kind):
    tc = learner(tilings=2, tiles=4, alpha=0.5, gamma=0.9, lam=0.5, traces=kind)
    s0, s1 = np.array([0.1, 0.1]), np.array([0.9, 0.9])
    f0, f1 = tc.active_tiles(s0), tc.active_tiles(s1)
    # step 1, non-terminal: Q is 0 everywhere, so delta = r = -1
    tc.learn(s0, 0, -1.0, s0, terminal=False)
    z = tc.get_state()["z"][0]
    np.testing.assert_allclose(z[0, f0], 1.0)
    assert np.count_nonzero(z) == 2
    w0 = tc.w[0, f0].copy()
    np.testing.assert_allclose(w0, 0.25 * -1.0)
    # step 2 from s0 again: accumulating adds 1 to the decayed 0.45, replacing sets 1
    a2 = int(tc.get_state()["next_action"][0, 1])
    tc.learn(s0, 0, -1.0, s1, terminal=True)
    z = tc.get_state()["z"][0]
    np.testing.assert_allclose(z[0, f0], 1.45 if kind == "accumulating" else 1.0)
    assert a2 in (0, 1, 2)
    # delta = -1 - Q(s0, 0) = -1 + 0.5; each active weight gets alpha/T * delta * z
    np.testing.assert_allclose(tc.w[0, f0], w0 + 0.25 * -0.5 * z[0, f0])
    assert not tc.w[:, f1].any()
    tc.end_episode()
    assert not tc.get_state()["z"].any()


def test_sarsa_acts_the_action_it_bootstrapped_on():
    tc = learner(epsilon=0.5, seed=3)
    rng = np.random.default_rng(0)
    for _ in range(50):
        s, s2 = rng.random(2), rng.random(2)
        tc.learn(s, int(rng.integers(3)), -1.0, s2, terminal=False)
        a2 = int(tc.get_state()["next_action"][0, 1])
        assert tc.act(s2) == a2
        assert tc.act(s2.copy()) == a2  # by value, not identity
    # the fused tick gives the same actions and weights as learn + act
    t1, t2 = learner(epsilon=0.3, seed=4), learner(epsilon=0.3, seed=4)
    for i in range(30):
        s, a, s2 = rng.random(2), int(rng.integers(3)), rng.random(2)
        t1.learn(s, a, -1.0, s2, False)
        explore = i % 5 != 4
        assert t1.act(s2, explore) == t2.learn_act(s, a, -1.0, s2, explore)
    np.testing.assert_array_equal(t1.w, t2.w)
    # the greedy query draws nothing and takes the first best action
    before = tc.get_state()["rng"].copy()
    tc.w[:] = 0.0
    assert tc.act(rng.random(2), explore=False) == 0
    np.testing.assert_array_equal(tc.get_state()["rng"], before)
    # exploring: ties are broken at random
    seen = {tc.act(rng.random(2)) for _ in range(60)}
    assert seen == {0, 1, 2}


def _curve(seed: int, steps: int = 3000) -> list:
    world = MountainCar()
    tc = make_learner("tile-coding", world.observation_space, world.action_space, {}, seed)
    return [
        (r["learning_steps"], r["mean_steps"])
        for r in train_run(world, tc, steps, 1500, seed, eval_grid=10)
    ]


def test_same_seed_same_curve_bit_for_bit():
    a, b = _curve(5), _curve(5)
    assert a == b
    assert a != _curve(6)


def test_learns_mountain_car():
    world = MountainCar()
    tc = make_learner("tile-coding", world.observation_space, world.action_space, {}, 1)
    curve = train_run(world, tc, 12000, 12000, seed=1, eval_grid=10)
    assert curve[0]["mean_steps"] > 300  # untrained
    assert curve[-1]["mean_steps"] < 110


def test_config_validation_names_the_field():
    for bad, field in [
        ({"tilings": 0}, "tilings"),
        ({"tiles": 2.5}, "tiles"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": float("nan")}, "alpha"),
        ({"gamma": 1.5}, "gamma"),
        ({"lam": -0.1}, "lam"),
        ({"epsilon": True}, "epsilon"),
        ({"traces": "dutch"}, "traces"),
        ({"anchor": "mid"}, "anchor"),
        ({"q_init": float("inf")}, "q_init"),
        ({"displacement": [1, 0]}, "displacement"),
        ({"action_bins": 1}, "action_bins"),
    ]:
        with pytest.raises(ValueError, match=field):
            TileCodingConfig(**bad)
    world = MountainCar()
    with pytest.raises(ValueError, match="unknown key"):
        make_learner("tile-coding", world.observation_space, world.action_space, {"lr": 1}, 0)
    with pytest.raises(ValueError, match="displacement has 3 entries"):
        learner(displacement=[1, 3, 5])
    with pytest.raises(ValueError, match="features per action"):
        TileCodingSarsa(Box(np.zeros(8), np.ones(8)), Discrete(3), TileCodingConfig(), 0)


def test_bad_transitions_raise_and_change_nothing():
    tc = learner()
    tc.learn(np.array([0.2, 0.2]), 1, -1.0, np.array([0.3, 0.3]), False)
    before = tc.get_state()
    for args, match in [
        (([np.nan, 0.2], 1, -1.0, [0.3, 0.3], False), "state must be finite"),
        (([0.2, 0.2], 1, -1.0, [0.3, np.inf], False), "next_state must be finite"),
        (([0.2, 0.2], 3, -1.0, [0.3, 0.3], False), "action"),
        (([0.2, 0.2], 1, float("nan"), [0.3, 0.3], False), "reward"),
        (([0.2], 1, -1.0, [0.3, 0.3], False), "shape"),
    ]:
        with pytest.raises(ValueError, match=match):
            tc.learn(*args)
    with pytest.raises(ValueError, match="finite"):
        tc.act([np.nan, 0.0])
    with pytest.raises(ValueError, match="finite"):
        tc.greedy_actions([[0.1, np.inf]])
    after = tc.get_state()
    for k in before:
        np.testing.assert_array_equal(before[k], after[k], err_msg=k)


def _drive(tc, world, steps):
    obs = world.state.copy()
    out = []
    for _ in range(steps):
        a = tc.act(obs)
        nxt, r, term, trunc, _ = world.step(a)
        out.append(tc.learn(obs, a, r, nxt, term))
        obs = nxt
        if term or trunc:
            tc.end_episode()
            obs, _ = world.reset()
    return out


def test_save_load_continues_bit_for_bit(tmp_path):
    world = MountainCar()
    tc = make_learner("tile-coding", world.observation_space, world.action_space, {}, 4)
    world.reset(seed=4)
    _drive(tc, world, 350)  # mid-episode: live traces and a pending a'
    path = tmp_path / "tc.npz"
    atomic_write_npz(path, **tc.get_state())
    tc2 = make_learner("tile-coding", world.observation_space, world.action_space, {}, 99)
    tc2.set_state(load_npz(path))
    w2 = MountainCar()
    w2.reset(seed=0)
    w2.set_state(world.state)
    w2.np_random = np.random.default_rng(11)
    world.np_random = np.random.default_rng(11)
    assert _drive(tc, world, 400) == _drive(tc2, w2, 400)
    np.testing.assert_array_equal(tc.w, tc2.w)
    # corrupt states are refused, naming the key
    st = tc.get_state()
    for key, value, match in [
        ("w", st["w"][:, :-1], "'w'"),
        ("z", st["z"].astype(np.float32), "'z'"),
        ("next_action", np.array([[1, 7]]), "pending action"),
        ("agent_ids", np.frombuffer(b"[true]", np.uint8), "agent_ids"),
        ("w", np.full_like(st["w"], np.nan), "NaN"),
    ]:
        with pytest.raises(ValueError, match=match):
            tc2.set_state({**st, key: value})
    with pytest.raises(ValueError, match="lacks"):
        tc2.set_state({k: v for k, v in st.items() if k != "rng"})


def test_box_actions_use_a_grid():
    box = Box(-np.ones(1), np.ones(1))
    tc = TileCodingSarsa(UNIT, box, TileCodingConfig(action_bins=5, epsilon=1.0), seed=0)
    a = tc.act(np.array([0.5, 0.5]))
    assert a.shape == (1,) and -1 <= a[0] <= 1
    tc.learn(np.array([0.5, 0.5]), np.array([0.49]), -1.0, np.array([0.5, 0.5]), True)
    assert tc.q_values(np.array([[0.5, 0.5]]))[0, 3] < 0  # learned at the nearest grid action 0.5
    assert tc.greedy_actions(np.array([[0.5, 0.5]])).shape == (1, 1)


def test_navbrain_keeps_one_trace_per_agent(tmp_path):
    brain = NavBrain(OBS, {"n": 3}, config={"learner": "tile-coding"}, seed=0)
    rng = np.random.default_rng(0)
    lo, hi = np.array(OBS["low"]), np.array(OBS["high"])

    def obs():
        return rng.uniform(lo, hi)

    brain.act(obs(), agent_id=0)
    brain.reward(-1.0, agent_id=0)
    brain.act(obs(), agent_id=0)  # agent 0 learned a transition: its trace is live
    z0 = brain.learner._mem.z.copy()
    assert z0.any()
    for _ in range(5):  # agent "b" runs a whole episode meanwhile
        brain.act(obs(), agent_id="b")
        brain.reward(-1.0, agent_id="b")
    brain.act(obs(), agent_id="b")
    brain.reward(-1.0, terminal=True, agent_id="b")
    st = brain.learner.get_state()
    ids = json.loads(bytes(st["agent_ids"]).decode())
    np.testing.assert_array_equal(st["z"][ids.index(0)], z0)  # untouched by b's steps and end
    # batch ticks, then save and load with two live traces: both brains continue alike
    X = np.array([obs() for _ in range(2)])
    brain.act_batch(X, agent_ids=[0, "c"])
    brain.reward_batch(np.array([-1.0, -1.0]), agent_ids=[0, "c"])
    brain.save(tmp_path / "b.npz")
    other = NavBrain.load(tmp_path / "b.npz")
    acts = []
    for b in (brain, other):
        r = np.random.default_rng(1)
        acts.append([])
        for t in range(40):
            agent = [0, "c", "d"][t % 3]
            acts[-1].append(b.act(r.uniform(lo, hi), agent_id=agent))
            b.reward(-1.0, terminal=t % 7 == 6, agent_id=agent)
    assert acts[0] == acts[1]
    np.testing.assert_array_equal(brain.learner.w, other.learner.w)
    assert brain.stats()["learner"] == "tile-coding"


def test_bench_learners_prints_the_tile_coding_ratio(capsys):
    from navbot.cli import main

    argv = ["bench", "learners", "--learners", "case-based,tile-coding"]
    assert main([*argv, "--steps", "300", "--ticks", "60"]) == 0
    text = capsys.readouterr().out
    assert "tile-coding" in text and "case-based tick / tile-coding tick:" in text


def test_curve_table_medians_and_steps_to_levels(tmp_path, capsys):
    (tmp_path / "curves").mkdir()
    base = {"episodes": 0, "amplitude": 1.0, "median_steps": 0.0, "max_steps": 0.0}
    base.update(success=1.0, items=0)
    for seed, means in enumerate([[400, 70, 58, 54], [400, 90, 61, 59], [400, 80, 59, 51]]):
        rows = [dict(base, learning_steps=5000 * i, mean_steps=m) for i, m in enumerate(means)]
        (tmp_path / "curves" / f"tiles-seed{seed}.csv").write_bytes(curve_csv_bytes(rows))
    table = curve_table(tmp_path, [5000, 15000], [60.0, 55.0])
    # medians 80 and 54; first <= 60 at 10k / 15k / 10k; first <= 55 at 15k / never / 15k
    assert "| tiles | 3 | 80.0 | 54.0 | 10k | 15k |" in table
    assert "| tiles | 2 | 80.0 | 56.5 | 12.5k | never |" in curve_table(
        tmp_path, [5000, 15000], [60.0, 55.0], seeds=2
    )
    assert curve_table_main([str(tmp_path / "nowhere")]) == 2
    assert "no curves/ folder" in capsys.readouterr().err
