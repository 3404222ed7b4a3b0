"""Declared interfaces: dependencies by use (the core imports no extra; a missing one is
named), the world protocols, the learner abilities with their defaults."""

from __future__ import annotations

import subprocess
import sys

import pytest

from navbot.extras import MissingExtra, require


def test_brain_and_learners_import_no_extra():
    code = (
        "import sys, navbot.brain, navbot.learners, navbot.cli, navbot.experiments.scenario;"
        "print(sorted({m.split('.')[0] for m in sys.modules} & "
        "{'pymunk', 'pygame', 'matplotlib', 'gymnasium', 'ray'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("module,extra", [("pymunk", "worlds"), ("matplotlib", "plots")])
def test_missing_extra_names_it(monkeypatch, module, extra):
    monkeypatch.setitem(sys.modules, module, None)  # import now fails as if not installed
    with pytest.raises(MissingExtra, match=rf"the thing needs '{module}'.*navbot\[{extra}\]"):
        require(module, "the thing")


def test_a_missing_module_inside_an_installed_one_is_not_blamed_on_an_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "json.nope", None)
    with pytest.raises(ModuleNotFoundError) as info:
        require("json.nope", "x")
    assert not isinstance(info.value, MissingExtra)


def test_worlds_declare_their_protocol():
    from navbot.worlds import make_world
    from navbot.worlds.protocols import MultiAgentWorld, SingleAgentWorld

    for name in ("mountain-car", "mountain-car-continuous", "hill"):
        world = make_world(name)
        assert (
            isinstance(world, SingleAgentWorld) and world.view is None if name == "hill" else True
        )
        assert isinstance(world, SingleAgentWorld)
    arena = make_world("arena")
    assert isinstance(arena, MultiAgentWorld) and not isinstance(arena, SingleAgentWorld)


def test_learner_abilities_are_declared_with_defaults():
    import numpy as np

    from navbot.learners import make_learner
    from navbot.learners.base import Learner
    from navbot.spaces import Box, Discrete

    obs = Box(np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    for name in ("tabular", "hedger", "sarsa-lambda", "case-based"):
        learner = make_learner(name, obs, Discrete(3), {}, seed=0)
        assert isinstance(learner, Learner)
        acts = learner.act_batch(np.zeros((4, 2)), explore=False)
        assert len(acts) == 4
        info = learner.explain(np.zeros(2))
        assert {"q", "best_action"} <= set(info)
        assert learner.plan(max_updates=3) >= 0
    with pytest.raises(ValueError, match="max_updates or max_seconds"):
        make_learner("tabular", obs, Discrete(3), {}, seed=0).plan()
