"""memory_age: remembered transitions age out of the planner's memory (issue 11)."""

import numpy as np
import pytest
from drivers import car_learner, drive

from navbot.learners.planning_change import AGE_EVERY

BASE = {"preset": "planning", "value_average": 0.0}


def ages(L):
    """The remembered entries' ages (transitions remembered since), and the last sweep's clock."""
    mem = L.memory
    clock = int(mem.meta[0]["clock"])
    filled = mem.filled[: int(mem.meta[0]["nf"])]
    return clock - mem.stamp[filled], clock // AGE_EVERY * AGE_EVERY


def test_entries_older_than_memory_age_are_dropped_at_each_sweep():
    w, old = car_learner(BASE, seed=3)
    drive(w, old, 3000, seed=3)
    w, L = car_learner({**BASE, "memory_age": 600}, seed=3)
    drive(w, L, 3000, seed=3)
    a, swept = ages(L)
    since = int(L.memory.meta[0]["clock"]) - swept  # remembered since the last sweep
    assert a.max() <= 600 + since
    assert ages(old)[0].max() > 600 + since  # without it such entries stay
    mem = L.memory  # the dense list of filled entries stays consistent
    filled = mem.filled[: int(mem.meta[0]["nf"])]
    np.testing.assert_array_equal(mem.fpos[filled], np.arange(filled.size))
    assert (mem.stamp[filled] > 0).all()
    assert int(mem.meta[0]["dropped"]) > int(old.memory.meta[0]["dropped"])


def test_memory_age_repeats_bit_for_bit_and_zero_is_the_learner_without_it():
    runs = []
    for cfg in ({**BASE, "memory_age": 600}, {**BASE, "memory_age": 600}, BASE,
                {**BASE, "memory_age": 0}):  # fmt: skip
        w, L = car_learner(cfg, seed=4)
        drive(w, L, 2500, seed=4)
        runs.append(L.cases.Q[: L.cases.n].copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[2], runs[3])
    assert runs[0].shape != runs[2].shape or not np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize("bad", [-1, 1.5, "many"])
def test_memory_age_validation_names_the_field(bad):
    with pytest.raises(ValueError, match="memory_age"):
        car_learner({**BASE, "memory_age": bad})
