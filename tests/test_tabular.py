import numpy as np
import pytest

from navbot.experiments.loop import train_run
from navbot.learners import make_learner
from navbot.worlds import MountainCar


def _learner(seed=0, **cfg):
    w = MountainCar()
    return w, make_learner("tabular", w.observation_space, w.action_space, cfg, seed)


def test_q_learning_update_by_hand():
    _, q = _learner(bins=10, alpha=0.5, gamma=0.9)
    s, s2 = np.array([-0.5, 0.0]), np.array([-0.3, 0.01])
    q.Q[q.cells(s2[None])[0]] = [1.0, 4.0, 2.0]
    delta = q.learn(s, 2, -1.0, s2, terminal=False)
    assert delta == pytest.approx(-1.0 + 0.9 * 4.0)
    assert q.Q[q.cells(s[None])[0], 2] == pytest.approx(0.5 * 2.6)
    delta = q.learn(s, 0, -1.0, s2, terminal=True)
    assert q.Q[q.cells(s[None])[0], 0] == pytest.approx(-0.5)


@pytest.mark.slow
def test_same_seed_same_curve():
    curves = []
    for _ in range(2):
        w, q = _learner(seed=3, bins=30)
        curves.append(train_run(w, q, 3000, 1000, seed=3))
    strip = [[{k: v for k, v in r.items() if k != "wall_seconds"} for r in c] for c in curves]
    assert strip[0] == strip[1]
    w, q = _learner(seed=4, bins=30)
    other = train_run(w, q, 3000, 1000, seed=4)
    assert [r["mean_steps"] for r in other] != [r["mean_steps"] for r in curves[0]]


@pytest.mark.slow
def test_learns_better_than_it_starts():
    w, q = _learner(seed=0, bins=20)
    curve = train_run(w, q, 40000, 40000, seed=0)
    assert curve[-1]["mean_steps"] < 0.6 * curve[0]["mean_steps"]


def test_state_round_trip_continues_identically():
    w, a = _learner(seed=1, bins=20)
    train_run(w, a, 2000, 2000, seed=1)
    _, b = _learner(seed=99, bins=20)
    b.set_state(a.get_state())
    states = np.random.default_rng(0).uniform([-1.2, -0.07], [0.5, 0.07], (200, 2))
    assert [a.act(s) for s in states] == [b.act(s) for s in states]


@pytest.mark.parametrize(
    "cfg, word",
    [
        ({"alpha": 0}, "alpha"),
        ({"bins": 1}, "bins"),
        ({"epsilon": 2}, "epsilon"),
        ({"alpah": 0.1}, "alpah"),
    ],
)
def test_bad_config(cfg, word):
    with pytest.raises(ValueError, match=word):
        _learner(**cfg)


def test_unknown_learner():
    with pytest.raises(ValueError, match="unknown learner"):
        make_learner("deep-q", MountainCar.observation_space, MountainCar().action_space, {}, 0)


def test_table_too_large_is_refused():
    from navbot.spaces import Box, Discrete

    box = Box(np.zeros(4), np.ones(4))
    with pytest.raises(ValueError, match="bins=100 over 4 state dimensions"):
        make_learner("tabular", box, Discrete(2), {}, 0)
