import numpy as np
import pytest

from navbot.evaluation import evaluate_policy, grid_starts
from navbot.optimum import solve_min_time
from navbot.spaces import Box
from navbot.worlds import MountainCar, velocity_heuristic


def test_grid_starts_are_cell_centres():
    box = Box(np.array([0.0, -1.0]), np.array([1.0, 1.0]))
    s = grid_starts(box, 2)
    assert s.tolist() == [[0.25, -0.5], [0.25, 0.5], [0.75, -0.5], [0.75, 0.5]]
    assert grid_starts(MountainCar.observation_space, 50).shape == (2500, 2)


def test_failing_starts_count_the_cap():
    world = MountainCar()
    res = evaluate_policy(world, lambda s: np.ones(len(s), dtype=np.int64), n_grid=10, cap=50)
    # coasting never climbs out of the valley from the low-energy starts
    assert res.max == 50 and 0 < res.success < 1
    assert res.mean == pytest.approx(res.steps.mean())
    assert np.all(res.steps[res.steps < 50] >= 1)


def test_evaluation_matches_a_hand_rollout():
    world = MountainCar()
    policy = velocity_heuristic(world)
    res = evaluate_policy(world, policy, n_grid=5, cap=500)
    starts = grid_starts(world.observation_space, 5)
    for s, n in zip(starts, res.steps):
        world.reset(options={"state": s})
        t, done = 0, False
        while not done and t < 500:
            push = 2 if world.state[1] >= 0 else 0
            done = world.step(push)[2]
            t += 1
        assert t == n


def test_velocity_heuristic_reference_figure():
    res = evaluate_policy(MountainCar(), velocity_heuristic(MountainCar()))
    assert res.n_starts == 2500 and res.success == 1.0
    assert res.mean == pytest.approx(51.8, abs=0.05)  # reference.md section 1


def test_optimum_on_a_reduced_grid_beats_the_heuristic():
    world = MountainCar()
    table = solve_min_time(world, np.arange(3), shape=(201, 201))
    res = evaluate_policy(world, table.greedy(world))
    heur = evaluate_policy(world, velocity_heuristic(world))
    assert res.success == 1.0
    assert 48.5 < res.mean < heur.mean  # the 1201 grid gives 49.2
    # the table's value at a start is close to the rolled-out steps there
    starts = np.array([[-0.5, 0.0]])
    v = table.value(starts)[0]
    steps = evaluate_policy(world, table.greedy(world), starts=starts).steps[0]
    assert abs(v - steps) < 8


def test_bad_cap_and_grid():
    with pytest.raises(ValueError, match="cap"):
        evaluate_policy(MountainCar(), velocity_heuristic(MountainCar()), cap=0)
    with pytest.raises(ValueError, match="grid"):
        solve_min_time(MountainCar(), np.arange(3), shape=(1,))
