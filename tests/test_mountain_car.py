import numpy as np
import pytest

from navbot.schedules import Constant, Drift, Reversal, schedule_from_dict
from navbot.worlds import MountainCar, make_world, velocity_heuristic


def test_one_step_by_hand():
    world = MountainCar()
    world.reset(options={"state": (-0.5, 0.0)})
    obs, reward, terminated, truncated, _ = world.step(2)  # push +1
    assert obs[1] == pytest.approx(0.0008231569958307428, abs=1e-15)
    assert obs[0] == pytest.approx(-0.49917684300416926, abs=1e-15)
    assert reward == -1.0 and not terminated and not truncated


def test_left_wall_is_inelastic():
    world = MountainCar()
    world.reset(options={"state": (-1.19, -0.02)})
    obs, *_ = world.step(1)  # no push; x + v' = -1.2077 would pass the wall
    assert obs.tolist() == [-1.2, 0.0]


def test_velocity_is_clipped():
    world = MountainCar()
    world.reset(options={"state": (-0.5, 0.0695)})
    obs, *_ = world.step(2)
    assert obs[1] == 0.07


def test_goal_terminates():
    world = MountainCar()
    world.reset(options={"state": (0.49, 0.02)})
    obs, _, terminated, truncated, _ = world.step(1)
    assert obs[0] == 0.5 and terminated and not truncated


def test_truncation_after_max_steps():
    world = MountainCar(max_episode_steps=3)
    world.reset(options={"state": (-0.5, 0.0)})
    flags = [world.step(1)[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_amplitude_reverses_the_engine():
    fwd, rev = MountainCar(), MountainCar(amplitude=-1.0)
    for w in (fwd, rev):
        w.reset(options={"state": (-0.5, 0.0)})
    a, b = fwd.step(2)[0], rev.step(0)[0]
    assert np.array_equal(a, b)


def test_continuous_matches_discrete_at_the_extremes():
    d, c = MountainCar(), MountainCar(continuous=True)
    for w in (d, c):
        w.reset(options={"state": (-0.3, 0.01)})
    assert np.array_equal(d.step(0)[0], c.step(np.array([-1.0]))[0])


def test_batch_step_matches_single_steps():
    world = MountainCar()
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.uniform(-1.2, 0.5, 50), rng.uniform(-0.07, 0.07, 50)])
    actions = rng.integers(0, 3, 50)
    nxt, term = world.batch_step(states, actions)
    for s, a, n, t in zip(states, actions, nxt, term):
        world.reset(options={"state": s})
        obs, _, terminated, *_ = world.step(int(a))
        assert np.array_equal(obs, n) and terminated == t


def test_reset_seed_is_deterministic():
    a = [MountainCar().reset(seed=7)[0] for _ in range(2)]
    assert np.array_equal(a[0], a[1])
    w = MountainCar()
    w.reset(seed=1)
    assert not np.array_equal(w.reset()[0], w.reset()[0])


@pytest.mark.parametrize("bad", [np.nan, 3, -1, 1.5, "left", [1, 2]])
def test_bad_discrete_action(bad):
    world = MountainCar()
    world.reset(seed=0)
    before = world.state.copy()
    with pytest.raises(ValueError, match="action"):
        world.step(bad)
    assert np.array_equal(world.state, before)


@pytest.mark.parametrize(
    "bad", [np.array([np.nan]), np.array([np.inf]), np.array([2.0]), np.array([0.1, 0.2])]
)
def test_bad_continuous_action(bad):
    world = MountainCar(continuous=True)
    world.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        world.step(bad)


@pytest.mark.parametrize("state", [(0.6, 0.0), (-0.5, 0.08), (np.nan, 0.0), (0.0,)])
def test_out_of_box_state(state):
    with pytest.raises(ValueError, match="state"):
        MountainCar().reset(options={"state": state})


def test_unknown_reset_option_and_world():
    with pytest.raises(ValueError, match="start"):
        MountainCar().reset(options={"start": 1})
    with pytest.raises(ValueError, match="unknown world"):
        make_world("moon-car")


def test_reversal_schedule():
    s = Reversal(every=5000)
    assert [s.amplitude(e) for e in (0, 4999, 5000, 9999, 10000)] == [1, 1, -1, -1, 1]
    assert s.change_points(12000) == [5000, 10000]


def test_drift_schedule():
    s = Drift(period=6000)
    assert s.amplitude(0) == pytest.approx(1.0)
    assert s.amplitude(1500) == pytest.approx(1.5)
    assert s.amplitude(4500) == pytest.approx(0.5)
    assert s.amplitude(6000) == pytest.approx(1.0)
    assert Constant(0.8).amplitude(123) == 0.8


def test_schedule_errors_name_the_field():
    with pytest.raises(ValueError, match="period"):
        Drift(period=0)
    with pytest.raises(ValueError, match="every"):
        Reversal(every=0)
    with pytest.raises(ValueError, match="unknown reversal schedule key"):
        schedule_from_dict({"kind": "reversal", "evrey": 10})
    with pytest.raises(ValueError, match="unknown schedule kind"):
        schedule_from_dict({"kind": "wobble"})


def test_velocity_heuristic_follows_the_engine_sign():
    world = MountainCar()
    pol = velocity_heuristic(world)
    states = np.array([[-0.5, 0.01], [-0.5, -0.01]])
    assert pol(states).tolist() == [2, 0]
    world.amplitude = -1.0
    assert pol(states).tolist() == [0, 2]
