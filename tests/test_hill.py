"""The hill world: pymunk Mountain-Car. Determinism, batching, calibration, validation."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from navbot.evaluation import evaluate_policy, grid_starts
from navbot.worlds import make_world, velocity_heuristic
from navbot.worlds.hill import GOAL_X, TRACK_SCALE, X_MIN, HillWorld

VALLEY = (-np.pi / 6 * TRACK_SCALE, 0.0)

TRAJECTORY_SCRIPT = """
import hashlib, numpy as np
from navbot.worlds.hill import HillWorld
w = HillWorld()
s, _ = w.reset(seed=7)
rng = np.random.default_rng(3)
out = [s]
for _ in range(60):
    s, r, term, trunc, _ = w.step(int(rng.integers(3)))
    out.append(s)
    if term:
        s, _ = w.reset()
        out.append(s)
print(hashlib.sha256(np.array(out).tobytes()).hexdigest())
"""


def test_same_seed_same_trajectory_across_fresh_processes():
    digests = [
        subprocess.run(
            [sys.executable, "-c", TRAJECTORY_SCRIPT], capture_output=True, text=True, check=True
        ).stdout.strip()
        for _ in range(2)
    ]
    assert len(digests[0]) == 64
    assert digests[0] == digests[1]


def test_batch_step_equals_single_cars_bit_for_bit():
    world = HillWorld()
    rng = np.random.default_rng(0)
    starts = grid_starts(world.observation_space, 30)  # 900 states: several lanes
    actions = rng.integers(0, 3, len(starts))
    batch, term = world.batch_step(starts, actions)
    for k in rng.choice(len(starts), 25, replace=False):
        alone = HillWorld()  # a brand-new world: its own fresh space
        one, t1 = alone.batch_step(starts[k : k + 1], actions[k : k + 1])
        assert np.array_equal(one[0], batch[k]), k
        assert t1[0] == term[k]
    # Order and company do not matter either.
    perm = rng.permutation(len(starts))[:300]
    sub, _ = world.batch_step(starts[perm], actions[perm])
    assert np.array_equal(sub, batch[perm])


def test_long_used_world_gives_the_transitions_of_a_new_one():
    used = HillWorld()
    used.reset(seed=1)
    for _ in range(50):
        used.step(2)
    used.batch_step(grid_starts(used.observation_space, 10), np.zeros(100, dtype=np.int64))
    states = np.array([[-3.0, 1.5], [4.0, -2.0], [X_MIN, -3.0]])
    a = used.batch_step(states, [2, 0, 1])[0]
    b = HillWorld().batch_step(states, [2, 0, 1])[0]
    assert np.array_equal(a, b)


def test_step_matches_batch_step_and_set_state_reads_back():
    world = HillWorld()
    s, info = world.reset(options={"state": (-5.0, 1.25)})
    assert s.tolist() == [-5.0, 1.25] and info["amplitude"] == 1.0
    expected = HillWorld().batch_step(np.array([[-5.0, 1.25]]), [2])[0][0]
    nxt, reward, term, trunc, _ = world.step(2)
    assert np.array_equal(nxt, expected) and reward == -1.0 and not term and not trunc
    world.set_state((2.5, -0.5))
    assert world.state.tolist() == [2.5, -0.5]
    assert np.array_equal(world.step(1)[0], HillWorld().batch_step([[2.5, -0.5]], [1])[0][0])


def test_full_throttle_from_the_valley_cannot_climb_out():
    world = HillWorld()
    s, _ = world.reset(options={"state": VALLEY})
    xs = []
    for _ in range(300):
        s, _, term, _, _ = world.step(2)
        assert not term
        xs.append(s[0])
    # It swings about the balance point on the near slope, never past x = 0 (goal: 6 m).
    assert max(xs) < 0.0 and min(xs[20:]) > VALLEY[0] - 1.0


def test_rocking_reaches_the_goal_from_the_valley():
    # The optimum's policy: value iteration on a coarse grid (the cached fine one is slow).
    from navbot.optimum import solve_min_time

    world = HillWorld()
    table = solve_min_time(world, np.arange(3), shape=(61, 61))
    res = evaluate_policy(world, table.greedy(world), starts=np.array([VALLEY]), cap=300)
    assert res.success == 1.0
    # The velocity heuristic rocks too, and is not faster than the optimum.
    heur = evaluate_policy(world, velocity_heuristic(world), starts=np.array([VALLEY]), cap=300)
    assert heur.success == 1.0 and heur.mean >= res.mean - 5


def test_goal_terminates_wall_stops_and_episodes_truncate():
    world = HillWorld(max_episode_steps=3)
    nxt, term = world.batch_step([[GOAL_X - 0.2, 5.0], [X_MIN, -6.0]], [2, 0])
    assert term.tolist() == [True, False]
    assert nxt[0, 0] == GOAL_X and nxt[1, 0] >= X_MIN
    world.reset(options={"state": VALLEY})
    flags = [world.step(1)[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_amplitude_is_live_and_continuous_actions_agree():
    states = np.array([[-6.0, 0.5], [1.0, -1.0]])
    disc = HillWorld()
    fwd = disc.batch_step(states, [2, 2])[0]
    disc.amplitude = -1.0  # a reversal schedule flips the engine
    assert np.array_equal(disc.batch_step(states, [0, 0])[0], fwd)
    disc.amplitude = 0.5
    weak = disc.batch_step(states, [2, 2])[0]
    assert not np.array_equal(weak, fwd)
    cont = make_world("hill-continuous")
    assert np.array_equal(cont.batch_step(states, [[1.0], [1.0]])[0], fwd)
    assert np.array_equal(cont.batch_step(states, [[3.0], [1.0]])[0], fwd)  # clipped to [-1, 1]
    cont.reset(options={"state": (-6.0, 0.5)})
    assert np.array_equal(cont.step(np.array([1.0]))[0], fwd[0])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda w: w.step(3), "action"),
        (lambda w: w.step(1.5), "action"),
        (lambda w: w.batch_step([[0.0, 0.0]], [np.nan]), "discrete actions"),
        (lambda w: w.batch_step([[0.0, np.nan]], [1]), "finite"),
        (lambda w: w.batch_step([[0.0, 9.0]], [1]), "outside the box"),
        (lambda w: w.batch_step([[0.0, 0.0, 0.0]], [1]), "shape"),
        (lambda w: w.batch_step([[0.0, 0.0]], [1, 1]), "2 actions for 1 states"),
        (lambda w: w.set_state((X_MIN - 1.0, 0.0)), "outside the box"),
        (lambda w: w.set_state((np.inf, 0.0)), "finite"),
        (lambda w: w.reset(options={"state": (0.0, 99.0)}), "outside the box"),
        (lambda w: w.reset(options={"start": (0.0, 0.0)}), "unknown reset option"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call(HillWorld())


def test_bad_continuous_action_and_constructor_arguments():
    cont = HillWorld(continuous=True)
    cont.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        cont.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="finite"):
        cont.batch_step([[0.0, 0.0]], [[np.inf]])
    with pytest.raises(ValueError, match="max_episode_steps"):
        HillWorld(max_episode_steps=0)
    with pytest.raises(ValueError, match="substeps"):
        HillWorld(substeps=0)
    with pytest.raises(ValueError, match="amplitude"):
        HillWorld(amplitude=float("nan"))


def test_seeded_starts_are_reproducible_and_inside_the_box():
    a, b = HillWorld(), HillWorld()
    starts_a = [a.reset(seed=5)[0]] + [a.reset()[0] for _ in range(5)]
    starts_b = [b.reset(seed=5)[0]] + [b.reset()[0] for _ in range(5)]
    assert np.array_equal(starts_a, starts_b)
    assert all(a.observation_space.contains(s) and s[0] < GOAL_X for s in starts_a)


def test_the_world_module_never_imports_pygame():
    code = (
        "import sys, navbot.worlds.hill as h; w = h.HillWorld(); w.reset(seed=0); w.step(1); "
        "print('pygame' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
