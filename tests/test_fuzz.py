"""Property-based fuzz of NavBrain (hypothesis) at a size that keeps the suite fast.

The floor sizes (10,000 calls, 5,000 mutated save files) run with ``navbot bench fuzz``.
"""

from __future__ import annotations

import pytest

pytest.importorskip("hypothesis")

from navbot.fuzz import fuzz_calls, fuzz_files, make_brains  # noqa: E402


@pytest.fixture(scope="module")
def brains():
    return make_brains(0)


def test_hostile_calls_raise_value_error_and_change_nothing(brains):
    counts = fuzz_calls(examples=50, seed=0, brains=brains)
    assert counts.inputs >= 100 and counts.value_errors > 0 and counts.ok > 0
    assert counts.bad == 0, counts.failures


def test_mutated_save_files_raise_value_error_or_load_a_working_brain(brains, tmp_path):
    counts = fuzz_files(examples=50, seed=0, brains=brains, tmpdir=tmp_path)
    assert counts.inputs == 50 and counts.value_errors > 0
    assert counts.bad == 0, counts.failures
