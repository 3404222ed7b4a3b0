"""Dependencies by use: the core imports none of the extras; a missing one is named."""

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
