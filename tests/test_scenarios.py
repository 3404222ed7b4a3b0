"""Every shipped scenario (scenarios/*.toml) runs in --quick form and meets its own
[quick.expect] assertions. A scenario without quick assertions fails: it must declare some."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from navbot.experiments.runner import run_scenario
from navbot.experiments.scenario import MissingLearnerError, load_scenario

SCENARIOS = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.toml"))


def test_scenarios_are_shipped():
    names = {p.stem for p in SCENARIOS}
    assert {"fig2", "fig3a-reversal", "fig3b-drift", "fig3b-drift-fast"} <= names


@pytest.mark.slow
@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_scenario_quick(path, tmp_path, tmp_path_factory, monkeypatch):
    monkeypatch.setenv("NAVBOT_CACHE", str(tmp_path_factory.getbasetemp() / "navbot-cache"))
    try:
        full = load_scenario(path)  # the full form must be valid too
        scenario = load_scenario(path, quick=True)
    except MissingLearnerError as exc:
        pytest.skip(f"learner not in this checkout yet: {exc}")
    assert full.name == scenario.name
    assert scenario.expect, f"{path.name}: declare [quick.expect] assertions for the quick run"
    # in this test worker (xdist already keeps both cores busy): no pool to start and no
    # kernels to load again per scenario; serial and pool runs write the same bytes
    # (test_harness, test_run_kinds)
    run_dir, summary = run_scenario(scenario, out=tmp_path / "run", workers=0, show_progress=False)
    failed = [r for r in summary["runs"] if not r["ok"]]
    assert not failed, failed[0].get("error")
    assert summary["status"] == "done"
    on_disk = json.loads((run_dir / "summary.json").read_text())
    assert on_disk["status"] == "done" and len(on_disk["runs"]) == len(summary["runs"])
    bad = [e for e in summary["expect"] if not e["ok"]]
    assert not bad, f"{path.name} quick expectations failed: {bad}"
