"""The benchmarks run end to end at toy sizes and print their tables (speed is measured by
running them for real, never here)."""

from __future__ import annotations

from navbot.cli import main


def test_casebase_and_learner_benches_run_and_print_their_rows(capsys):
    args = ["bench", "casebase", "--sizes", "300,600", "--queries", "40", "--ticks", "40"]
    assert main([*args, "--rounds", "1", "--train", "2000"]) == 0
    out = capsys.readouterr().out
    assert "2-D uniform" in out and "8-D near a 2-D plane" in out
    assert "numpy reference" in out and "FRBA 2-D" in out
    args = ["bench", "learners", "--steps", "200", "--ticks", "40"]
    assert main([*args, "--learners", "tabular,case-based,tile-coding"]) == 0
    out = capsys.readouterr().out
    assert "ratios (x) are to case-based" in out
    rows = [line.split()[0] for line in out.splitlines()[2:5]]
    assert rows == ["tabular", "case-based", "tile-coding"]
