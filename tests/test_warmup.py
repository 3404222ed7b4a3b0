"""Kernel warm-up: plain-Python kernels give the compiled kernels' results bit for bit."""

import numpy as np
import pytest

from navbot import NavBrain
from navbot.cli import main
from navbot.warmup import python_kernels, status, twins_supported, warmup


def _drive(act_space, ticks=150):
    brain = NavBrain({"low": [-1.2, -0.07], "high": [0.5, 0.07]}, act_space, seed=3)
    rng = np.random.default_rng(0)
    s = rng.uniform([-1.2, -0.07], [0.5, 0.07])
    for t in range(ticks):
        brain.act(s)
        s = np.clip(s + rng.normal(0, [0.05, 0.005]), [-1.2, -0.07], [0.5, 0.07])
        brain.reward(-1.0, terminal=t % 50 == 49)
    greedy = brain.act_batch(rng.uniform([-1.2, -0.07], [0.5, 0.07], (30, 2)), explore=False)
    return brain.learner.get_state(), greedy, brain.explain(s)["q"]


@pytest.mark.parametrize("act_space", [{"n": 3}, {"low": [-1.0], "high": [1.0]}])
def test_plain_python_kernels_match_compiled_bit_for_bit(act_space):
    if not twins_supported():
        pytest.skip("the kernels take numba structs; background warm-up then blocks instead")
    warmup()
    compiled = _drive(act_space)
    with python_kernels():
        from navbot.learners import casebase

        assert casebase.CaseBase._rehash.__globals__ is not vars(casebase)  # really switched
        plain = _drive(act_space)
    state_c, greedy_c, q_c = compiled
    state_p, greedy_p, q_p = plain
    assert sorted(state_c) == sorted(state_p)
    for key in state_c:
        np.testing.assert_array_equal(state_c[key], state_p[key], err_msg=key)
    np.testing.assert_array_equal(greedy_c, greedy_p)
    np.testing.assert_array_equal(q_c, q_p)


def test_warmup_status_and_cli(capsys):
    assert NavBrain.warmup()["done"]
    assert status()["error"] is None
    assert main(["warmup"]) == 0
    assert "kernels" in capsys.readouterr().err


def test_brain_rejects_unknown_warmup_mode():
    with pytest.raises(ValueError, match="warmup must be"):
        NavBrain({"low": [0.0], "high": [1.0]}, {"n": 2}, warmup="later")


def test_warmup_compiles_what_every_preset_and_learner_calls():
    # a kernel signature added after warm-up is a compile (or cache load) stall in a game
    from navbot.kernels import _dispatchers, _kernel_modules
    from navbot.learners import LEARNERS

    warmup()

    def signatures() -> int:
        return sum(len(d.signatures) for d in _dispatchers(_kernel_modules()).values())

    before = signatures()
    configs = [{"learner": "case-based", "preset": p} for p in LEARNERS["case-based"][1].PRESETS]
    for config in [*configs, *({"learner": n} for n in LEARNERS)]:
        _drive_config(config)
    assert signatures() == before


def _drive_config(config):
    brain = NavBrain({"low": [-1.0, -1.0], "high": [1.0, 1.0]}, {"n": 3}, config, seed=1)
    for t in range(30):
        brain.act(np.array([0.1 * (t % 7) - 0.3, 0.2]))
        brain.reward(-1.0, terminal=t == 20)
    brain.act_batch(np.zeros((3, 2)), explore=False)
