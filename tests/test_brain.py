"""NavBrain: tick semantics, many agents, truncation, persistence, bad input, explain/stats."""

from __future__ import annotations

import dataclasses
import pickle
import zipfile

import numpy as np
import pytest

from navbot import NavBrain
from navbot.brain import FORMAT, BrainConfig, as_space
from navbot.io import atomic_write_npz, load_npz
from navbot.learners import LEARNERS, make_learner
from navbot.spaces import Box, Discrete
from navbot.worlds import MountainCar

OBS = {"low": [-1.2, -0.07], "high": [0.5, 0.07]}
TAB = {"learner": "tabular", "learner_config": {"bins": 10, "epsilon": 0.3, "alpha": 0.5}}
LEARNER_CONFIGS = {"tabular": TAB["learner_config"]}
if "case-based" in LEARNERS:
    LEARNER_CONFIGS["case-based"] = {}
LEARNER_CONFIGS["tile-coding"] = {"epsilon": 0.1}
# every other learner NavBrain accepts, at its defaults
LEARNER_CONFIGS.update({name: {} for name in LEARNERS if name not in LEARNER_CONFIGS})


def brain_for(name="tabular", seed=0, **extra):
    cfg = {"learner": name, "learner_config": dict(LEARNER_CONFIGS[name]), **extra}
    return NavBrain(OBS, {"n": 3}, config=cfg, seed=seed)


def random_obs(rng, n=None):
    lo, hi = np.array(OBS["low"]), np.array(OBS["high"])
    return rng.uniform(lo, hi, size=(2,) if n is None else (n, 2))


class Spy:
    """Wraps a learner and records every learn() call."""

    def __init__(self, learner):
        self.inner = learner
        self.calls = []

    def learn(self, s, a, r, s2, terminal):
        self.calls.append((np.array(s), a, float(r), np.array(s2), bool(terminal)))
        return self.inner.learn(s, a, r, s2, terminal)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def snapshot(brain, tmp_path):
    path = tmp_path / "snap.npz"
    brain.save(path)
    return load_npz(path)


def assert_same(a: dict, b: dict):
    assert sorted(a) == sorted(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# -- tick semantics -------------------------------------------------------------------
def test_transition_completes_at_next_act_with_summed_rewards():
    brain = brain_for()
    spy = brain.learner = Spy(brain.learner)
    a0 = brain.act([0.0, 0.0])
    brain.reward(-1.0)
    brain.reward(-0.5)
    assert spy.calls == []  # nothing learned until the transition completes
    brain.act([0.1, 0.01])
    (s, a, r, s2, term), *_ = spy.calls
    assert s.tolist() == [0.0, 0.0] and a == a0 and r == -1.5 and s2.tolist() == [0.1, 0.01]
    assert not term
    brain.act([0.2, 0.02])  # no reward reported: reward 0
    assert spy.calls[1][2] == 0.0 and spy.calls[1][0].tolist() == [0.1, 0.01]


def test_terminal_learns_at_once_without_bootstrap_and_ends_the_transition():
    brain = NavBrain(OBS, {"n": 3}, {"learner": "tabular", "learner_config": {"bins": 2}})
    spy = brain.learner = Spy(brain.learner)
    learner = spy.inner
    learner.Q[:] = -100.0  # bootstrapping would pull the target far below the reward
    a = brain.act([0.0, 0.0])
    brain.reward(-1.0, terminal=True)
    assert len(spy.calls) == 1 and spy.calls[0][4] is True
    cell = learner.cells(np.array([[0.0, 0.0]]))[0]
    assert learner.Q[cell, a] == pytest.approx(-100 + 0.5 * (-1 + 100))
    with pytest.raises(ValueError, match="before any act"):
        brain.reward(-1.0)
    brain.act([0.1, 0.0])  # a fresh start: nothing to complete
    assert len(spy.calls) == 1
    assert brain.stats()["terminals"] == 1


def test_truncation_never_bootstraps_across_the_jump():
    brain = NavBrain(OBS, {"n": 3}, {"learner": "tabular", "learner_config": {"bins": 2}})
    spy = brain.learner = Spy(brain.learner)
    before = spy.inner.Q.copy()
    brain.act([-1.0, 0.0])
    brain.reward(-1.0, truncated=True)  # respawn: the pre-jump state is unknown
    brain.act([0.4, 0.06])  # the post-jump observation
    brain.reward(-1.0)
    brain.act([0.45, 0.06])
    assert len(spy.calls) == 1  # the truncated transition was dropped
    s, _, _, s2, _ = spy.calls[0]
    assert s.tolist() == [0.4, 0.06] and s2.tolist() == [0.45, 0.06]
    changed = np.argwhere(spy.inner.Q != before)
    assert len(changed) == 1  # only the post-jump cell learned; the pre-jump cell did not
    st = brain.stats()
    assert st["truncations"] == 1 and st["dropped"] == 1


def test_truncation_with_final_obs_bootstraps_from_it():
    brain = brain_for()
    spy = brain.learner = Spy(brain.learner)
    brain.act([-1.0, 0.0])
    brain.reward(-1.0, truncated=True, final_obs=[-0.9, 0.01])
    (s, _, r, s2, term), *_ = spy.calls
    assert s2.tolist() == [-0.9, 0.01] and not term and r == -1.0
    assert brain.pending_agents() == []
    brain.act([0.3, 0.0])
    assert len(spy.calls) == 1
    assert brain.stats()["dropped"] == 0


def test_terminal_wins_over_truncated():
    brain = brain_for()
    spy = brain.learner = Spy(brain.learner)
    brain.act([0.0, 0.0])
    brain.reward(-1.0, terminal=True, truncated=True)
    assert spy.calls[0][4] is True


@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
def test_greedy_act_is_a_pure_query(tmp_path, name):
    brain = brain_for(name)
    rng = np.random.default_rng(1)
    for _ in range(20):
        brain.act(random_obs(rng))
        brain.reward(-1.0)
    before = snapshot(brain, tmp_path)
    for _ in range(5):
        a = brain.act(random_obs(rng), explore=False)
        assert isinstance(a, int)
    brain.act_batch(random_obs(rng, 7), explore=False)
    brain.explain(random_obs(rng))
    brain.stats()
    after = snapshot(brain, tmp_path)
    # only the query counter moved
    hb, ha = (json_header(x) for x in (before, after))
    assert ha["counts"].pop("queries") == hb["counts"].pop("queries") + 12
    assert ha == hb
    assert_same({k: v for k, v in before.items() if k != "header"}, without_header(after))


def test_greedy_act_can_learn_when_asked():
    brain = brain_for()
    spy = brain.learner = Spy(brain.learner)
    brain.act([0.0, 0.0], explore=False, learn=True)
    brain.reward(-1.0)
    brain.act([0.1, 0.0], explore=False, learn=True)
    assert len(spy.calls) == 1


def json_header(arrays):
    import json

    return json.loads(bytes(arrays["header"]).decode())


def without_header(arrays):
    return {k: v for k, v in arrays.items() if k != "header"}


# -- many agents ----------------------------------------------------------------------
def test_two_interleaved_agents_learn_as_their_own_transitions():
    rng = np.random.default_rng(3)
    traj = {"a": random_obs(rng, 30), 7: random_obs(rng, 30)}
    brain = brain_for(seed=5)
    ref = make_learner(
        "tabular", brain.observation_space, brain.action_space, TAB["learner_config"], 5
    )
    last = {}
    for t in range(30):
        for agent in ("a", 7):
            s = traj[agent][t]
            a = brain.act(s, agent_id=agent)
            if agent in last:  # the same call order on a bare learner: learn, then act
                ref.learn(*last[agent], s, False)
            a_ref = ref.act(s, explore=True)
            assert a == a_ref
            last[agent] = (s, a, -1.0 - t)
            brain.reward(-1.0 - t, agent_id=agent)
    np.testing.assert_array_equal(brain.learner.Q, ref.Q)
    assert sorted(map(str, brain.pending_agents())) == ["7", "a"]


def test_batch_ticks_pair_each_agents_transitions():
    brain = brain_for()
    spy = brain.learner = Spy(brain.learner)
    rng = np.random.default_rng(0)
    X0, X1 = random_obs(rng, 4), random_obs(rng, 4)
    ids = [10, 11, "x", 13]
    A0 = brain.act_batch(X0, agent_ids=ids)
    assert A0.shape == (4,) and A0.dtype == np.int64
    brain.reward_batch(
        [-1.0, -2.0, -3.0, -4.0], agent_ids=ids, terminal=[False, True, False, False]
    )
    brain.act_batch(X1, agent_ids=ids)
    assert len(spy.calls) == 4  # one terminal at once, three completed at the second act
    term = spy.calls[0]
    assert term[4] and term[0].tolist() == X0[1].tolist() and term[2] == -2.0
    for (s, a, r, s2, t), i in zip(spy.calls[1:], [0, 2, 3]):
        assert s.tolist() == X0[i].tolist() and s2.tolist() == X1[i].tolist()
        assert a == A0[i] and r == -1.0 - i and not t


def test_batch_greedy_matches_single_greedy():
    brain = brain_for()
    rng = np.random.default_rng(2)
    for _ in range(50):
        brain.act(random_obs(rng))
        brain.reward(-1.0)
    X = random_obs(rng, 20)
    single = [brain.act(x, explore=False) for x in X]
    np.testing.assert_array_equal(brain.act_batch(X, explore=False), single)


def test_reward_batch_truncation_with_final_obs_rows():
    brain = brain_for()
    spy = brain.learner = Spy(brain.learner)
    brain.act_batch(np.zeros((3, 2)))
    F = np.array([[np.nan, np.nan], [0.1, 0.0], [0.2, 0.0]])  # row 0 unused: may be NaN
    brain.reward_batch([-1.0, -1.0, -1.0], truncated=np.array([False, True, True]), final_obs=F)
    assert [c[3].tolist() for c in spy.calls] == [[0.1, 0.0], [0.2, 0.0]]
    assert brain.pending_agents() == [0]


# -- persistence ----------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
def test_save_load_continues_bit_for_bit(tmp_path, name):
    rng = np.random.default_rng(4)
    brain = brain_for(name, seed=9)
    world = MountainCar()
    obs, _ = world.reset(seed=1)
    for t in range(300):
        a = brain.act(obs)
        obs, r, term, trunc, _ = world.step(a)
        brain.reward(r, terminal=term, truncated=trunc)
        if term or trunc:
            obs, _ = world.reset()
        if t % 3 == 0:  # other agents with pending transitions, some rewarded
            brain.act(random_obs(rng), agent_id=f"bot{t % 2}")
            if t % 2:
                brain.reward(-2.0, agent_id=f"bot{t % 2}")
    path = tmp_path / "brain.npz"
    brain.save(path)
    loaded = NavBrain.load(path)
    assert sorted(map(str, loaded.pending_agents())) == sorted(map(str, brain.pending_agents()))
    assert behaviour_stats(brain) == behaviour_stats(loaded)
    rest = random_obs(rng, 200)
    for t, x in enumerate(rest):
        agent = ("bot0", "bot1", 0)[t % 3]
        assert brain.act(x, agent_id=agent) == loaded.act(x, agent_id=agent)
        brain.reward(-1.0, agent_id=agent, terminal=t % 17 == 0)
        loaded.reward(-1.0, agent_id=agent, terminal=t % 17 == 0)
    X = random_obs(rng, 50)
    np.testing.assert_array_equal(brain.learner.q_values(X), loaded.learner.q_values(X))
    assert behaviour_stats(brain) == behaviour_stats(loaded)


def behaviour_stats(brain):
    """stats() without what depends on allocation (a restored case base is sized to fit)."""
    st = brain.stats()
    st.pop("bytes")
    st["learner_stats"] = {
        k: v for k, v in st["learner_stats"].items() if k not in ("bytes", "capacity")
    }
    return st


@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
def test_save_load_continuous_actions(tmp_path, name):
    cfg = {"learner": name, "learner_config": {"bins": 5} if name == "tabular" else {}}
    brain = NavBrain(OBS, {"low": [-1.0], "high": [1.0]}, cfg)
    for x in ([0.2, 0.0], [0.21, 0.001], [0.3, 0.01]):
        brain.act(x)
        brain.reward(-1.0)
    a = brain.act([0.0, 0.0])
    assert isinstance(a, np.ndarray) and a.shape == (1,)
    a[0] = 99.0  # the caller's copy; the brain's pending action must not change
    brain.reward(-1.0)
    brain.save(tmp_path / "b.npz")
    loaded = NavBrain.load(tmp_path / "b.npz")
    assert -1.0 <= load_npz(tmp_path / "b.npz")["pending_actions"][0, 0] <= 1.0
    for x in ([0.1, 0.01], [0.11, 0.012], [0.12, 0.013]):
        np.testing.assert_array_equal(brain.act(x), loaded.act(x))
        brain.reward(-1.0)
        loaded.reward(-1.0)
    X = random_obs(np.random.default_rng(0), 20)
    np.testing.assert_array_equal(brain.learner.q_values(X), loaded.learner.q_values(X))


@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
@pytest.mark.parametrize("act_space", [{"n": 3}, {"low": [-1.0, 0.0], "high": [1.0, 2.0]}])
def test_empty_batches(name, act_space):
    brain = NavBrain(OBS, act_space, {"learner": name})
    k = () if "n" in act_space else (2,)
    assert brain.act_batch(np.zeros((0, 2))).shape == (0, *k)
    assert brain.act_batch(np.zeros((0, 2)), explore=False).shape == (0, *k)
    brain.reward_batch([])
    assert brain.stats()["ticks"] == 0


def test_default_learner_is_case_based():
    brain = NavBrain(OBS, {"n": 3})
    assert brain.stats()["learner"] == "case-based" and brain.stats()["cases"] == 0
    with pytest.raises(ValueError, match="before any act"):
        brain.reward(-1.0)
    assert brain.stats()["ticks"] == 0


def test_bench_brain_runs_small(tmp_path, capsys):
    import json

    from navbot.cli import main

    out = tmp_path / "bench.json"
    argv = ["bench", "brain", "--sizes", "50,200", "--ticks", "40", "--rounds", "2"]
    argv += ["--tile-train", "100"]
    assert main([*argv, "--batch", "20", "--bots", "4", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ratio 200/50 cases" in text and "x tabular" in text and "states/s" in text
    assert "x tile coding" in text and "tile coding's (measured side by side)" in text
    res = json.loads(out.read_text())
    assert res["ticks"] == 40 and res["tick_us_200"] > 0 and res["bytes_per_case_50"] > 0
    assert res["tile_coding_tick_us"] > 0 and res["ratio_tile_coding_50"] > 0


def _write_npz(path, **arrays):
    atomic_write_npz(path, **arrays)
    return path


class _Boom:
    ran = False

    def __reduce__(self):
        return (_Boom._explode, ())

    @staticmethod
    def _explode():
        _Boom.ran = True
        return "exploded"


def test_corrupt_or_foreign_files_raise_and_execute_nothing(tmp_path):
    import json

    good = tmp_path / "good.npz"
    brain_for().save(good)
    arrays = load_npz(good)
    header = json.loads(bytes(arrays["header"]).decode())

    def with_header(**changes):
        h = {**header, **changes}
        return {**arrays, "header": np.frombuffer(json.dumps(h).encode(), dtype=np.uint8)}

    bad = {
        "random.npz": None,
        "pickle.npz": None,
        "npy.npz": None,
        "truncated.npz": None,
        "objects.npz": None,
        "no_header.npz": {k: v for k, v in arrays.items() if k != "header"},
        "foreign.npz": with_header(format="someone-else"),
        "future.npz": with_header(version=99),
        "not_json.npz": {**arrays, "header": np.frombuffer(b"\xff\xfe{", dtype=np.uint8)},
        "bad_space.npz": with_header(action_space={"kind": "tree"}),
        "bad_config.npz": with_header(config={"learner": "tabular", "bogus": 1}),
        "missing_learner.npz": {k: v for k, v in arrays.items() if not k.startswith("learner.")},
        "bad_pending.npz": with_header(agents=[0, 1]),
    }
    (tmp_path / "random.npz").write_bytes(np.random.default_rng(0).bytes(500))
    (tmp_path / "pickle.npz").write_bytes(pickle.dumps(_Boom()))
    np.save(tmp_path / "npy.npy", np.zeros(3))
    (tmp_path / "npy.npz").write_bytes((tmp_path / "npy.npy").read_bytes())
    (tmp_path / "truncated.npz").write_bytes(good.read_bytes()[:300])
    with zipfile.ZipFile(tmp_path / "objects.npz", "w") as zf:
        with zf.open("header.npy", "w") as f:
            np.lib.format.write_array(f, np.array([_Boom()], dtype=object), allow_pickle=True)
    for name, content in bad.items():
        if content is not None:
            _write_npz(tmp_path / name, **content)
        with pytest.raises(ValueError, match="navbot"):
            NavBrain.load(tmp_path / name)
    assert not _Boom.ran
    assert FORMAT in bytes(arrays["header"]).decode()


# -- bad input leaves the brain unchanged ---------------------------------------------
@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
def test_every_bad_input_raises_and_changes_nothing(tmp_path, name):
    brain = brain_for(name, out_of_box="raise")
    rng = np.random.default_rng(0)
    for t in range(10):
        brain.act(random_obs(rng), agent_id=t % 2)
        brain.reward(-1.0, agent_id=t % 2)
    brain.act(random_obs(rng), agent_id=1)  # agent 1 pending, not rewarded yet
    before = snapshot(brain, tmp_path)
    nan, inf = float("nan"), float("inf")
    bad_calls = [
        ("observation must be finite", lambda: brain.act([nan, 0.0])),
        ("observation must be finite", lambda: brain.act([0.0, inf])),
        ("shape", lambda: brain.act([0.0, 0.0, 0.0])),
        ("shape", lambda: brain.act([[0.0, 0.0]])),
        ("numeric", lambda: brain.act(["a", "b"])),
        ("outside the observation box", lambda: brain.act([0.0, 0.5])),
        ("agent_id", lambda: brain.act([0.0, 0.0], agent_id=1.5)),
        ("agent_id", lambda: brain.act([0.0, 0.0], agent_id=True)),
        ("explore", lambda: brain.act([0.0, 0.0], explore="yes")),
        ("learn", lambda: brain.act([0.0, 0.0], learn=1)),
        ("before any act", lambda: brain.reward(-1.0, agent_id=2)),
        ("before any act", lambda: brain.reward(-1.0, agent_id="nobody", terminal=True)),
        ("reward must be finite", lambda: brain.reward(nan, agent_id=1)),
        ("reward must be finite", lambda: brain.reward(-inf, agent_id=1)),
        ("reward must be a real", lambda: brain.reward("1", agent_id=1)),
        ("reward must be a real", lambda: brain.reward(True, agent_id=1)),
        ("terminal", lambda: brain.reward(-1.0, terminal="yes", agent_id=1)),
        ("truncated", lambda: brain.reward(-1.0, truncated=None, agent_id=1)),
        ("final_obs is only", lambda: brain.reward(-1.0, agent_id=1, final_obs=[0.0, 0.0])),
        (
            "final_obs must be finite",
            lambda: brain.reward(-1, truncated=True, agent_id=1, final_obs=[nan, 0.0]),
        ),
        ("shape", lambda: brain.act_batch(np.zeros((3, 3)))),
        ("finite", lambda: brain.act_batch([[0.0, 0.0], [nan, 0.0]])),
        ("unique", lambda: brain.act_batch(np.zeros((2, 2)), agent_ids=[1, 1])),
        ("2 observations", lambda: brain.act_batch(np.zeros((2, 2)), agent_ids=[1])),
        ("agent\\(s\\) \\[5\\]", lambda: brain.reward_batch([-1.0, -1.0], agent_ids=[1, 5])),
        ("rewards must be finite", lambda: brain.reward_batch([nan], agent_ids=[1])),
        ("terminal", lambda: brain.reward_batch([-1.0], agent_ids=[1], terminal=[1])),
        (
            "final_obs must have shape",
            lambda: brain.reward_batch(
                [-1.0], agent_ids=[1], truncated=True, final_obs=np.zeros((2, 2))
            ),
        ),
    ]
    for match, call in bad_calls:
        with pytest.raises(ValueError, match=match):
            call()
    after = snapshot(brain, tmp_path)
    assert_same(before, after)


@pytest.mark.parametrize(
    "obs_space, act_space, match",
    [
        (OBS, {"n": 0}, "n >= 1"),
        (OBS, {"n": 2.5}, "n >= 1"),
        (OBS, {"low": [1.0], "high": [0.0]}, "high > low"),
        (OBS, {"low": [0.0]}, "'high'"),
        (OBS, {"n": 3, "hight": 1}, "unknown key"),
        (OBS, "left-right", "action_space"),
        (OBS, {"low": [0.0], "high": [float("inf")]}, "finite"),
        ({"n": 4}, {"n": 3}, "box of reals"),
        ({"low": [0, 0], "high": [1, float("nan")]}, {"n": 3}, "finite"),
        ({"low": ["a"], "high": [1]}, {"n": 3}, "numeric"),
    ],
)
def test_bad_spaces_raise(obs_space, act_space, match):
    with pytest.raises(ValueError, match=match):
        NavBrain(obs_space, act_space, config=TAB)


@pytest.mark.parametrize(
    "config, match",
    [
        ({"learner": "tabular", "lerner_config": {}}, "lerner_config"),
        ({"learner": "tabular", "learner_config": {"bogus": 1}}, "bogus"),
        ({"learner": "tabular", "learner_config": {"alpha": 2.0}}, "alpha"),
        ({"learner": "nope"}, "nope"),
        ({"learner": "tabular", "out_of_box": "wrap"}, "wrap"),
        ("tabular", "config"),
        *(
            [
                ({"learner": "case-based", "learner_config": {"tau_s": 0.0}}, "tau_s"),
                ({"learner": "case-based", "learner_config": {"tau_s": -1.0}}, "tau_s"),
                ({"learner": "case-based", "learner_config": {"delta_s": 0.2}}, "delta_s"),
                ({"learner": "case-based", "learner_config": {"gamma": 1.5}}, "gamma"),
            ]
            if "case-based" in LEARNERS
            else []
        ),
    ],
)
def test_bad_config_raises(config, match):
    with pytest.raises(ValueError, match=match):
        NavBrain(OBS, {"n": 3}, config=config)
    with pytest.raises(ValueError, match="seed"):
        NavBrain(OBS, {"n": 3}, config=TAB, seed=-1)


def test_config_forms():
    from navbot.learners.tabular import TabularConfig

    for cfg in (
        TabularConfig(bins=7),
        BrainConfig(learner="tabular", learner_config=TabularConfig(bins=7)),
        {"learner": "tabular", "learner_config": {"bins": 7}},
    ):
        assert NavBrain(OBS, {"n": 3}, config=cfg).learner.config.bins == 7


def test_space_forms():
    assert as_space({"n": 3, "values": [-1, 0, 1]}) == Discrete(3, (-1.0, 0.0, 1.0))
    box = as_space({"low": [0, 0], "high": [1, 2], "names": ["x", "y"]})
    assert isinstance(box, Box) and box.names == ("x", "y") and box.high.tolist() == [1, 2]

    class GymLike:  # duck-typed Gymnasium spaces
        def __init__(self, **kw):
            self.__dict__.update(kw)

    assert as_space(GymLike(n=4, start=0)) == Discrete(4)
    with pytest.raises(ValueError, match="start at 0"):
        as_space(GymLike(n=4, start=1))
    assert as_space(GymLike(low=np.zeros(2), high=np.ones(2))).dim == 2


# -- out-of-box, explain, stats -------------------------------------------------------
def test_out_of_box_observations_are_clipped_and_counted():
    brain = brain_for()
    spy = brain.learner = Spy(brain.learner)
    brain.act([0.7, -0.08])
    brain.reward(-1.0)
    brain.act([0.0, 0.0])
    assert spy.calls[0][0].tolist() == [0.5, -0.07]
    assert brain.stats()["clipped"] == 1
    assert brain.explain([9.0, 9.0])["observation"].tolist() == [0.5, 0.07]
    assert brain.stats()["clipped"] == 1  # explain changes nothing


@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
def test_explain_and_stats(name):
    brain = brain_for(name)
    world = MountainCar()
    obs, _ = world.reset(seed=0)
    for _ in range(100):
        obs2, r, term, trunc, _ = world.step(brain.act(obs))
        brain.reward(r, terminal=term, truncated=trunc)
        obs = world.reset()[0] if term or trunc else obs2
    ex = brain.explain(obs)
    for key in ("q", "best_action", "observation"):
        assert key in ex, key
    if name in ("case-based", "tabular"):  # the others explain only q
        k = len(ex["case_ids"])
        assert k >= 1 and ex["centres"].shape == (k, 2) and ex["weights"].shape == (k,)
        assert np.all(ex["weights"] > 0) and np.isclose(np.sum(ex["weights"]), 1.0)
    assert ex["q"].shape == (3,) and int(ex["best_action"]) == int(np.argmax(ex["q"]))
    assert int(ex["best_action"]) == brain.act(obs, explore=False)
    st = brain.stats()
    assert st["learner"] == name and st["ticks"] == 100 and st["cases"] >= 1
    assert repr(brain).startswith(f"NavBrain({name}, {st['cases']} cases, 100 ticks")
    assert st["bytes"] > 0 and st["pending"] in (0, 1)
    assert st["updates"] == st["transitions"] == 100 - st["dropped"] - st["pending"]


@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
def test_game_loop_learns_exactly_as_the_training_loop(name):
    from navbot.evaluation import grid_starts
    from navbot.experiments.loop import seeds_for, train_run

    fast = name in ("case-based", "tabular")  # the baselines are slower per step
    steps, cfg = 3000 if fast else 600, LEARNER_CONFIGS[name]
    world = MountainCar()
    brain = NavBrain(
        world.observation_space, world.action_space, {"learner": name, "learner_config": cfg}, 5
    )
    # the brain's resolved config (its default preset included)
    resolved = dataclasses.asdict(brain.learner.config)
    ref = make_learner(name, world.observation_space, world.action_space, resolved, 5)
    train_run(world, ref, steps, eval_every=steps, seed=1, eval_grid=4, eval_cap=20)
    world = MountainCar(max_episode_steps=200)
    obs, _ = world.reset(seed=seeds_for(1)[0])
    for _ in range(steps):
        nxt, r, term, trunc, _ = world.step(brain.act(obs))
        # a time limit: the true next state is known, so bootstrap from it (as train_run does)
        brain.reward(r, terminal=term, truncated=trunc, final_obs=nxt if trunc else None)
        obs = world.reset()[0] if term or trunc else nxt
    brain.act(obs)  # completes the last transition, which train_run learned at once
    X = grid_starts(world.observation_space, 20)
    np.testing.assert_array_equal(ref.q_values(X), brain.learner.q_values(X))
    assert brain.stats()["truncations"] > 0 and (brain.stats()["terminals"] > 0 or not fast)


@pytest.mark.parametrize("name", sorted(LEARNER_CONFIGS))
def test_same_seed_same_brain_other_seed_other_actions(name):
    rng = np.random.default_rng(8)
    X = random_obs(rng, 300)
    runs = []
    for seed in (3, 3, 4):
        brain = brain_for(name, seed=seed)
        acts = []
        for x in X:
            acts.append(brain.act(x))
            brain.reward(-1.0)
        runs.append((acts, brain.learner.q_values(X)))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][0] != runs[2][0]  # exploration draws differ with the seed


def test_high_dimensional_observations():
    lo, hi = np.zeros(5), np.arange(1.0, 6.0)
    brain = NavBrain({"low": lo, "high": hi}, {"n": 2}, TAB | {"learner_config": {"bins": 3}})
    spy = brain.learner = Spy(brain.learner)
    brain.act(hi + 1.0)  # clipped
    brain.reward(-1.0)
    brain.act(lo)
    assert spy.calls[0][0].tolist() == hi.tolist() and brain.stats()["clipped"] == 1
    for bad in ([0, 0, 0, 0, float("nan")], np.zeros(4)):
        with pytest.raises(ValueError, match="finite|shape"):
            brain.act(bad)
    assert brain.stats()["ticks"] == 2


@pytest.mark.parametrize(
    "world, cfg",
    [
        ("mountain-car", {"preset": "planning", "epsilon_when": "always"}),
        ("mountain-car", {"preset": "model-free", "epsilon": 0.2}),
        ("mountain-car-continuous", {"preset": "planning", "action_bins": 3}),
    ],
)
def test_tick_on_the_brains_checked_copies_equals_learn_act(world, cfg):
    """NavBrain's tick hands its own checked copies to the learner (_learn_act_owned):
    the same actions, values and random draws as through learn_act's checks."""
    from navbot.worlds import make_world

    w = make_world(world)
    brains = [NavBrain(w.observation_space, w.action_space, {"learner_config": cfg}, seed=5)
              for _ in range(2)]  # fmt: skip
    brains[1]._fused = brains[1].learner.learn_act
    acts = [[], []]
    for b, out in zip(brains, acts):
        obs, _ = w.reset(seed=2)
        for _ in range(400):
            a = b.act(obs)
            out.append(np.asarray(a, dtype=np.float64))
            obs, r, term, trunc, _ = w.step(a)
            b.reward(r, terminal=term, truncated=trunc)
            if term or trunc:
                obs, _ = w.reset()
    np.testing.assert_array_equal(np.array(acts[0]), np.array(acts[1]))
    A, B = (b.learner for b in brains)
    n = A.cases.n
    assert n == B.cases.n and n > 10
    np.testing.assert_array_equal(A.cases.Q[:n], B.cases.Q[:n])
    assert A.rng.random() == B.rng.random()
