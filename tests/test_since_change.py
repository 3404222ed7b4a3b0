"""since_change: a reversal's swap judges the surprises since the change only (issue 11)."""

import numpy as np
import pytest
from drivers import car_learner

from navbot.learners.case_based import CaseBasedConfig
from navbot.learners.planning_change import SURPRISE_GAP

BASE = {"preset": "planning", "replay": 8, "surprise": 3.0, "value_average": 1000.0}


def reversal(config, wait=False):
    """Left (0) and right (2) remembered everywhere; then a few of right's transitions with
    a wrong displacement (a wall's), a quiet spell, and the engine reverses. Returns the
    learner, the averaged values just before the reversal and (shifts, swaps) at the first
    shift. ``wait``: right is not taken until left shifted ("swap": then it is, until the
    two swapped)."""
    _, L = car_learner({**BASE, **config})
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.uniform(-1.1, 0.3, 120), rng.uniform(-0.05, 0.05, 120)])

    def visit(push, actions=(0, 2), rows=states, kick=0.0):
        for s in rows:
            for a in actions:
                x = s + rng.normal(0.0, [0.003, 0.0003])
                dv = (a - 1) * 0.001 * push - 0.0025 * np.cos(3 * x[0]) + kick
                L.learn(x, a, -1.0, x + [x[1] + dv, dv], False)

    for _ in range(3):
        visit(1.0)
    visit(1.0, actions=(2,), rows=states[:12], kick=0.006)  # surprises unrelated to a change
    visit(1.0, actions=(0,), rows=states[12 : 12 + SURPRISE_GAP + 8])  # then a quiet spell
    mem = L.memory
    assert mem.spread[2] == 0 and mem.shift[2, 1] > 8  # right's statistics hold them
    before = L.average.Q[: L.cases.n].copy()
    shifts = []
    for i, s in enumerate(states):  # the engine reverses (right is taken less); stop at
        visit(-1.0, actions=(0, 2) if i % 3 == 0 and not wait else (0,), rows=[s])
        if mem.spread[2] > 0:  # the first shift
            break
    shifts.append((mem.spread[2], mem.spread[3]))
    for s in states if wait == "swap" else ():
        visit(-1.0, actions=(2,), rows=[s])
        if mem.spread[3] > 0:
            break
    return L, before, shifts[0]


def test_the_partner_judged_since_the_change_swaps_at_the_first_shift():
    _, _, (shifts, swaps) = reversal({})
    assert shifts == 1 and swaps == 0  # the old surprises bend right's mean: it waits
    L, _, (shifts, swaps) = reversal({"since_change": True})
    assert shifts == 1 and swaps == 1
    svec = L.memory.svec
    assert np.abs(svec).sum() > 0  # the samples are kept only with since_change
    L0, _, _ = reversal({})
    assert not L0.memory.svec.any()


def test_a_swap_swaps_the_average_instead_of_restarting_it():
    for since in (False, True):
        L, before, _ = reversal({"since_change": since})
        av = L.average
        for _ in range(40):  # the average's next step (every 32 learning steps)
            L.learn(np.array([-0.5, 0.0]), 1, -1.0, np.array([-0.5, 0.0]), False)
        m = min(av.m, before.shape[0])
        if since:  # the averaged values swapped (closer to the swapped ones), age kept
            q, b = av.Q[:m], before[:m]
            assert np.abs(q - b[:, ::-1]).sum() < 0.5 * np.abs(q - b).sum()
            assert av.age > 500
        else:
            assert av.age <= 64  # restarted from the raw values at the shift


def test_a_swap_after_a_wait_takes_the_average_from_when_the_shift_began_to_wait():
    for since in (False, True):
        L, before, (shifts, swaps) = reversal({"since_change": since}, wait="swap")
        assert (shifts, swaps) == (1, 0) and L.memory.spread[3] == 1  # waited, then swapped
        av = L.average
        for _ in range(40):
            L.learn(np.array([-0.5, 0.0]), 1, -1.0, np.array([-0.5, 0.0]), False)
        m = min(av.m, before.shape[0])
        q, b = av.Q[:m], before[:m]
        if since:  # the snapshot, relabelled; the average's age from then
            assert np.abs(q - b[:, ::-1]).sum() < 0.5 * np.abs(q - b).sum()
            assert av.age > 500 and av.snap is None
        else:
            assert av.age <= 64


def test_the_waiting_snapshot_is_saved_and_restored():
    L, _, _ = reversal({"since_change": True}, wait="first")
    for _ in range(40):  # the average's next step sees the waiting shift
        L.learn(np.array([-0.5, 0.0]), 1, -1.0, np.array([-0.5, 0.0]), False)
    state = L.get_state()
    assert L.average.snap is not None and "average_snap" in state
    _, L2 = car_learner({**BASE, "since_change": True})
    L2.set_state(state)
    np.testing.assert_array_equal(L2.average.snap, L.average.snap)
    assert L2.average.snap_age == L.average.snap_age
    state["average_snap"] = state["average_snap"][:, :2]
    with pytest.raises(ValueError, match="snap"):
        L2.set_state(state)


def test_since_change_repeats_bit_for_bit_and_off_is_the_default():
    runs = [reversal(c)[0].cases.Q.copy() for c in ({"since_change": True},) * 2]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert CaseBasedConfig().since_change is False
    a, b = reversal({})[0], reversal({"since_change": True})[0]
    assert not np.array_equal(a.cases.Q, b.cases.Q)  # on: a different run


@pytest.mark.parametrize("bad", [2, "yes"])
def test_since_change_validation_names_the_field(bad):
    with pytest.raises(ValueError, match="since_change"):
        car_learner({**BASE, "since_change": bad})
