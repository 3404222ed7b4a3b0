"""memory_age: remembered transitions retire from the planner's replays (issue 11)."""

import numpy as np
import pytest
from drivers import car_learner, drive

from navbot.learners.planning_change import AGE_EVERY

BASE = {"preset": "planning", "value_average": 0.0}


def entries(L):
    """Ages (transitions remembered since) of the replayed entries and of the retired ones
    (stamped, out of the replays' list), and the remembered transitions since the last sweep."""
    mem = L.memory
    clock = int(mem.meta[0]["clock"])
    filled = mem.filled[: int(mem.meta[0]["nf"])]
    retired = np.flatnonzero((mem.stamp > 0) & (mem.fpos < 0))
    return clock - mem.stamp[filled], clock - mem.stamp[retired], clock % AGE_EVERY


def test_entries_older_than_memory_age_are_no_longer_replayed():
    w, old = car_learner(BASE, seed=3)
    drive(w, old, 3000, seed=3)
    w, L = car_learner({**BASE, "memory_age": 600}, seed=3)
    drive(w, L, 3000, seed=3)
    replayed, retired, since = entries(L)
    assert replayed.max() <= 600 + since
    assert retired.size > 0 and retired.min() > 600
    kept, none, _ = entries(old)  # without it, old entries stay in the replays
    assert kept.max() > 600 + since and none.size == 0
    mem = L.memory  # the dense list of replayed entries stays consistent
    filled = mem.filled[: int(mem.meta[0]["nf"])]
    np.testing.assert_array_equal(mem.fpos[filled], np.arange(filled.size))
    assert (mem.stamp[filled] > 0).all()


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


def test_a_reversal_still_swaps_the_values_after_an_action_retired():
    # every case remembers left (0) and right (2); then only left is taken for long enough
    # that right's entries retire; the engine reverses: right's retired entries still give
    # the actions' old effects and right's surprises, so the two swap at the first shift
    _, L = car_learner({**BASE, "replay": 8, "surprise": 3.0, "memory_age": 300})
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.uniform(-1.1, 0.3, 120), rng.uniform(-0.05, 0.05, 120)])

    def visit(push, actions=(0, 2)):
        for s in states:
            for a in actions:
                x = s + rng.normal(0.0, [0.003, 0.0003])
                dv = (a - 1) * 0.001 * push - 0.0025 * np.cos(3 * x[0])
                L.learn(x, a, -1.0, x + [x[1] + dv, dv], False)

    for _ in range(3):
        visit(1.0)
    for _ in range(5):
        visit(1.0, actions=(0,))
    mem, m = L.memory, L.memory.memory
    right = (np.arange(mem.stamp.size) // m) % 3 == 2
    assert ((mem.stamp > 0) & right).any() and not (mem.fpos[right] >= 0).any()
    assert mem.spread[2] == 0
    visit(-1.0)
    assert mem.spread[2] == 1 and mem.spread[3] == 1  # one shift, one swap


@pytest.mark.parametrize("bad", [-1, 1.5, "many"])
def test_memory_age_validation_names_the_field(bad):
    with pytest.raises(ValueError, match="memory_age"):
        car_learner({**BASE, "memory_age": bad})
