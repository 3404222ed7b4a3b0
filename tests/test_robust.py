"""NavBrain holds under bad input: the failure modes of issue 14, one test each."""

from __future__ import annotations

import json
import os
import time
import zipfile

import numpy as np
import pytest

from navbot import NavBrain
from navbot.io import atomic_write_bytes, atomic_write_npz, load_npz

OBS = {"low": [-1.2, -0.07], "high": [0.5, 0.07]}
X = [0.0, 0.0]


def state_of(brain, path):
    brain.save(path)
    out = load_npz(path)
    os.unlink(path)
    return out


def assert_same(a, b):
    assert sorted(a) == sorted(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize(
    "config, match",
    [
        ({"learner_config": {"index_cell": 1e-6}}, "index_cell"),
        ({"learner_config": {"index_cell": 0.1}, "learner": "case-based"}, None),
        ({"learner_config": {"max_cases": 10**30}}, "max_cases"),
        ({"learner_config": {"sigma_s": 1e-300}}, "sigma_s"),
        ({"learner_config": {"frba_iters": 10**9}}, "frba_iters"),
        ({"learner": "sarsa-lambda", "learner_config": {"alpha": "x"}}, "alpha"),
    ],
)
def test_configs_that_would_hang_or_overflow_are_refused(config, match):
    if match is None:  # a small cell in 2-D is fine: 21^2 cells a query at most
        NavBrain(OBS, 3, config=config).act(X)
        return
    with pytest.raises(ValueError, match=match):
        NavBrain(OBS, 3, config=config)


@pytest.mark.parametrize(
    "act_space, match",
    [({"n": 10**6}, "n <= "), ({"low": [0] * 7, "high": [1] * 7}, "action grid")],
)
def test_action_spaces_that_would_exhaust_memory_are_refused(act_space, match):
    with pytest.raises(ValueError, match=match):
        NavBrain(OBS, act_space)


def test_high_dimensional_grid_index_is_refused_with_advice():
    with pytest.raises(ValueError, match="index='brute'"):
        NavBrain({"low": [0] * 20, "high": [1] * 20}, 3)
    brain = NavBrain({"low": [0] * 20, "high": [1] * 20}, 3, {"learner_config": {"index": "brute"}})
    assert brain.act(np.full(20, 0.5)) in (0, 1, 2)


def test_reward_overflow_is_refused_at_the_call_and_the_agent_stays_usable(tmp_path):
    brain = NavBrain(OBS, 3)
    brain.act(X)
    brain.reward(6e99)
    before = state_of(brain, tmp_path / "s.npz")
    for bad in (1e308, 10**400, -1e101):
        with pytest.raises(ValueError, match="reward"):
            brain.reward(bad)
    with pytest.raises(ValueError, match="summed reward"):
        brain.reward(6e99, terminal=True)
    assert_same(before, state_of(brain, tmp_path / "s.npz"))
    assert brain.pending_agents() == [0]  # the failed terminal kept the transition
    brain.act(X)  # not locked
    brain.reward(-1.0, terminal=True)
    assert brain.stats()["terminals"] == 1


def test_batch_is_all_or_nothing(tmp_path):
    brain = NavBrain(OBS, 3)
    brain.act_batch(np.zeros((3, 2)))
    brain.reward_batch([0.0, 0.0, 9e99])
    before = state_of(brain, tmp_path / "s.npz")
    with pytest.raises(ValueError, match="agent 2"):
        brain.reward_batch([1.0, 1.0, 9e99])
    assert_same(before, state_of(brain, tmp_path / "s.npz"))
    for _ in range(3):  # retries learn each agent once, not again and again
        brain.act_batch(np.zeros((3, 2)))
    assert brain.stats()["updates"] == 9


@pytest.mark.parametrize(
    "call",
    [
        lambda b: b.act(["1", "2"]),
        lambda b: b.act([True, 0.0]),
        lambda b: b.act_batch([[0.0, False]]),
        lambda b: b.reward_batch(["1"]),
        lambda b: b.reward_batch([True]),
        lambda b: b.reward(np.bool_(True)),
        lambda b: b.act(np.array(["0", "0"])),
        lambda b: b.act([1 + 0j, 0.0]),
    ],
)
def test_strings_and_bools_are_not_numbers(call, tmp_path):
    brain = NavBrain(OBS, 3)
    brain.act(X)
    before = state_of(brain, tmp_path / "s.npz")
    with pytest.raises(ValueError, match="numeric|real"):
        call(brain)
    assert_same(before, state_of(brain, tmp_path / "s.npz"))


@pytest.mark.parametrize(
    "obs, act",
    [({"low": [], "high": []}, 3), (OBS, {"n": 3, "values": [-1, float("inf"), 1]})],
)
def test_degenerate_spaces_are_refused(obs, act):
    with pytest.raises(ValueError, match="dimensions|finite"):
        NavBrain(obs, act)


# -- save files -----------------------------------------------------------------------
@pytest.fixture
def saved(tmp_path):
    brain = NavBrain(OBS, 3)
    for t in range(5):
        brain.act([0.1 * t - 0.5, 0.0])
        brain.reward(-1.0)
    path = tmp_path / "good.npz"
    brain.save(path)
    return path, load_npz(path)


def rewrite(path, arrays, header=None, **changes):
    arrays = {**arrays, **changes}
    h = json.loads(bytes(arrays["header"]).decode()) if header is None else header
    if isinstance(h, dict) and "arrays" in h:
        h["arrays"] = {k: [v.dtype.str, list(v.shape)] for k, v in arrays.items() if k != "header"}
    text = h if isinstance(h, str) else json.dumps(h)
    arrays["header"] = np.frombuffer(text.encode(), dtype=np.uint8)
    atomic_write_npz(path, **arrays)
    return path


def test_header_values_that_overflow_or_nest_are_refused(saved, tmp_path):
    path, arrays = saved
    text = bytes(arrays["header"]).decode()
    h = json.loads(text)
    bad = [
        text.replace('"ticks": 5', '"ticks": Infinity'),
        text.replace('"ticks": 5', '"ticks": 1e400'),
        text.replace('"ticks": 5', '"ticks": true'),
        text[:-1] + ', "x": ' + "[" * 50000 + "]" * 50000 + "}",
        json.dumps({**h, "seed": 2**200}),
    ]
    for i, t in enumerate(bad):
        assert t != text
        with pytest.raises(ValueError, match="navbot"):
            NavBrain.load(rewrite(tmp_path / f"b{i}.npz", arrays, header=t))


def test_rng_is_restored_from_an_allow_list_only(saved, tmp_path):
    path, arrays = saved
    state = np.random.get_state()
    for name, value in (("bit_generator", "seed"), ("bit_generator", "__import__")):
        rng = json.loads(bytes(arrays["learner.rng"]).decode()) | {name: value}
        blob = np.frombuffer(json.dumps(rng).encode(), dtype=np.uint8)
        with pytest.raises(ValueError, match="bit generator"):
            NavBrain.load(rewrite(tmp_path / "r.npz", arrays, **{"learner.rng": blob}))
    rng = json.loads(bytes(arrays["learner.rng"]).decode())
    rng["state"]["state"] = 2**200
    blob = np.frombuffer(json.dumps(rng).encode(), dtype=np.uint8)
    with pytest.raises(ValueError, match="rng state"):
        NavBrain.load(rewrite(tmp_path / "r.npz", arrays, **{"learner.rng": blob}))
    assert np.all(np.random.get_state()[1] == state[1])  # the global generator untouched


def test_dtypes_and_shapes_are_checked(saved, tmp_path):
    path, arrays = saved
    q = arrays["learner.cases_q"]
    for change in (q > 0, q.astype(np.float32), q[:, :2], q.reshape(-1)):
        with pytest.raises(ValueError, match="cases_q"):
            NavBrain.load(rewrite(tmp_path / "d.npz", arrays, **{"learner.cases_q": change}))
    # the header's array list must match too, even when the dtype would pass
    h = json.loads(bytes(arrays["header"]).decode())
    h["arrays"]["learner.cases_q"] = ["<f8", [99, 3]]
    text = json.dumps(h)
    a = {**arrays, "header": np.frombuffer(text.encode(), dtype=np.uint8)}
    atomic_write_npz(tmp_path / "m.npz", **a)
    with pytest.raises(ValueError, match="header says"):
        NavBrain.load(tmp_path / "m.npz")


def test_deflate_bomb_is_refused_before_decompression(tmp_path):
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("header.npy", "w", force_zip64=True) as f:
            zero = bytes(1 << 22)
            for _ in range(10):  # 42 MB of zeros, 40 KB on disk
                f.write(zero)
    t0 = time.process_time()
    with pytest.raises(ValueError, match="byte limit"):
        NavBrain.load(path, max_bytes=1 << 24)
    assert time.process_time() - t0 < 1.0  # refused from the directory, not inflated


def test_fifo_and_directories_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "brain.npz"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="navbot"):
        NavBrain.load(fifo)
    with pytest.raises((ValueError, IsADirectoryError)):
        NavBrain.load(tmp_path)


def test_stale_temporary_files_are_cleaned_on_the_next_save(tmp_path):
    target = tmp_path / "bot.npz"
    dead = tmp_path / ".bot.npz.999999999.abcd1234.tmp"  # pid that cannot be alive
    legacy = tmp_path / ".bot.npz.k2j3h4g5.tmp"
    mine = tmp_path / f".bot.npz.{os.getpid()}.zzzz.tmp"
    other = tmp_path / ".other.npz.999999999.abcd.tmp"
    for p in (dead, legacy, mine, other):
        p.write_bytes(b"x" * 100)
    os.utime(legacy, (time.time() - 3600, time.time() - 3600))
    atomic_write_bytes(target, b"data")
    assert target.read_bytes() == b"data"
    assert not dead.exists() and not legacy.exists()
    assert mine.exists() and other.exists()  # a live writer's, another file's


# -- trace learners -------------------------------------------------------------------
def test_sarsa_lambda_keeps_one_trace_per_agent(tmp_path):
    brain = NavBrain(OBS, 3, {"learner": "sarsa-lambda"}, seed=1)
    rng = np.random.default_rng(0)
    lo, hi = np.array(OBS["low"]), np.array(OBS["high"])
    for _ in range(10):
        for agent in (0, 1):
            brain.act(rng.uniform(lo, hi), agent_id=agent)
            brain.reward(-1.0, agent_id=agent)
    learner = brain.learner
    learner.select_agent(1)
    traces1 = learner.e_q.copy()
    assert np.any(traces1 != 0)
    brain.act(rng.uniform(lo, hi), agent_id=0)
    brain.reward(-1.0, terminal=True, agent_id=0)  # agent 0's episode ends
    learner.select_agent(1)
    n = learner.n_cases
    np.testing.assert_array_equal(learner.e_q[:n], traces1[:n])  # agent 1's traces intact
    # save/load keeps every agent's traces: both continue bit for bit
    brain.save(tmp_path / "s.npz")
    loaded = NavBrain.load(tmp_path / "s.npz")
    for t in range(20):
        x, agent = rng.uniform(lo, hi), t % 2
        assert brain.act(x, agent_id=agent) == loaded.act(x, agent_id=agent)
        brain.reward(-1.0, agent_id=agent, terminal=t % 7 == 0)
        loaded.reward(-1.0, agent_id=agent, terminal=t % 7 == 0)
    np.testing.assert_array_equal(brain.learner.q, loaded.learner.q)


# -- long play ------------------------------------------------------------------------
def test_value_bound_clips_case_values_to_the_discounted_reward_range(tmp_path):
    from navbot.learners.case_based import BOUND_EVERY

    brain = NavBrain(OBS, 3, seed=0, warmup="now")
    rng = np.random.default_rng(0)
    lo, hi = np.array(OBS["low"]), np.array(OBS["high"])
    for _ in range(50):
        brain.act(rng.uniform(lo, hi))
        brain.reward(-1.0)
    cb = brain.learner.cases
    cb.Q[: cb.n] *= 50.0  # drift far outside the bound [-100 - 100, 0 + 100]
    cb.Q[0], cb.Q[1] = 177.0, -500.0
    for _ in range(BOUND_EVERY):
        brain.act(rng.uniform(lo, hi))
        brain.reward(-1.0)
        if brain.learner._bound_in == BOUND_EVERY:  # this tick clipped
            break
    q = cb.Q[: cb.n]
    assert q.min() == pytest.approx(-200.0) and q.max() == pytest.approx(100.0)
    brain.save(tmp_path / "b.npz")  # the bound's state is saved: both continue alike
    loaded = NavBrain.load(tmp_path / "b.npz")
    for _ in range(2 * BOUND_EVERY):
        x = rng.uniform(lo, hi)
        assert brain.act(x) == loaded.act(x)
        brain.reward(-1.0)
        loaded.reward(-1.0)
    n = brain.learner.cases.n
    np.testing.assert_array_equal(brain.learner.cases.Q[:n], loaded.learner.cases.Q[:n])
    off = NavBrain(OBS, 3, {"learner_config": {"value_bound": False}})
    off.act(X)
    off.reward(-1.0)
    off.act(X)
    off.learner.cases.Q[:] = 500.0
    for _ in range(BOUND_EVERY + 1):
        off.act(X)
    assert off.learner.cases.Q.max() > 400.0


def test_a_cap_below_the_natural_size_warns_with_the_measured_size():
    from navbot.worlds import MountainCar

    game = MountainCar(max_episode_steps=200)
    config = {"learner_config": {"max_cases": 40, "tau_s": 0.2, "delta_s": 0.06}}
    brain = NavBrain(game.observation_space, game.action_space, config, seed=0)
    obs = game.reset(seed=0)[0]
    with pytest.warns(RuntimeWarning, match=r"max_cases=40 .* touch (\d+) Delta_s-cells"):
        for _ in range(3000):
            obs2, r, goal, time_up, _ = game.step(brain.act(obs))
            brain.reward(r, terminal=goal, truncated=time_up)
            obs = game.reset()[0] if goal or time_up else obs2
    assert brain.stats()["learner_stats"]["evicted"] >= 40
