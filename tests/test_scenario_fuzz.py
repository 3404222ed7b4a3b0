"""Broken variants of every shipped scenario fail at load with a ScenarioError naming the
file: no traceback, and none accepted only to fail later (navbot.bench.scenario_fuzz)."""

from __future__ import annotations

from pathlib import Path

import pytest

from navbot.bench.scenario_fuzz import check_one, mutants_of

SCENARIOS = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.toml"))
# an arena file takes ~1 s to load (it builds its arenas): the fuzz of one of them is the
# test (the one with changes); `navbot bench scenario-fuzz` loads every variant of all
ARENAS = {p.stem for p in SCENARIOS if 'kind = "arena"' in p.read_text()}
FUZZED = [p for p in SCENARIOS if p.stem not in ARENAS or p.stem == "arena-change"]


@pytest.mark.parametrize("path", FUZZED, ids=[p.stem for p in FUZZED])
def test_every_broken_variant_is_rejected_at_load(tmp_path, path):
    outcomes = {mid: check_one(tmp_path, mid, text) for mid, text in mutants_of(path)}
    assert len(outcomes) >= 50
    bad = {mid: out for mid, out in outcomes.items() if not out.startswith("rejected: ")}
    assert not bad


def test_a_directory_is_rejected(tmp_path):
    assert check_one(tmp_path, "dir", None).endswith("expected a scenario file, got a directory")


def test_the_fuzz_can_fail(tmp_path):
    # an unbroken file loads, and the check says so: the fuzz would see an accepted variant
    assert check_one(tmp_path, "ok", SCENARIOS[0].read_text()) == "accepted"
