"""One harness for every kind: the CSVs it writes are the kind's own bytes for the task
(nothing lost or reordered on the way), and --resume / --report-only work for every kind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from navbot.experiments.arena import _csv as arena_csv
from navbot.experiments.curve import curve_csv_bytes
from navbot.experiments.harness import run_scenario
from navbot.experiments.scenario import get_kind, load_scenario
from navbot.experiments.sweep import parse_grid, run_sweep

CURVE = """
name = "tiny-curve"
seeds = 2
steps = 1200
eval_every = 400
eval_grid = 6
eval_cap = 150
optimum = { enabled = false }

[learners.tabular]
config = { bins = 12, epsilon = 0.1 }
"""

ARENA = """
name = "tiny-arena"
kind = "arena"
seeds = 2
minutes = 0.2
eval_every = 0.1
eval_goals = 3
eval_bots = 3
baselines = false

[world]
layout = "pillars"

[learners.case-based]
config = { tau_s = 0.6, delta_s = 0.3, action_bins = 3 }
"""

GYM = """
name = "tiny-gym"
kind = "gym"
env = "MountainCar-v0"
seeds = 2
steps = 300
eval_every = 150
eval_episodes = 2

[learners.case-based]
"""


def _gym_csv(value: dict) -> bytes:
    from navbot.experiments.gym_kind import curve_csv

    return curve_csv(value["curve"])


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("NAVBOT_CACHE", str(tmp_path_factory.getbasetemp() / "navbot-cache"))


def _csvs(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run_dir / "curves").glob("*.csv"))}


def _direct(scenario, to_csv) -> dict[str, bytes]:
    """Each task executed in this process without the harness, serialized by the kind."""
    kind = get_kind(scenario.kind)
    out = {}
    for tid, task in kind.tasks(scenario):
        value = kind.execute(task, lambda f: None)
        out[f"{tid}.csv"] = to_csv(value)
    return out


@pytest.mark.parametrize(
    "text,to_csv",
    [
        (CURVE, lambda v: curve_csv_bytes(v["rows"])),
        (ARENA, lambda v: arena_csv(v["arena_rows"])),
        (GYM, _gym_csv),
    ],
    ids=["curve", "arena", "gym"],
)
def test_harness_csvs_are_the_kinds_bytes_and_resume_keeps_them(tmp_path, text, to_csv):
    if text is GYM:
        pytest.importorskip("gymnasium")
    path = tmp_path / "s.toml"
    path.write_text(text)
    sc = load_scenario(path)
    kw = {"show_progress": False, "make_plots": False}
    run_dir, summary = run_scenario(sc, out=tmp_path / "run", workers=0, **kw)
    assert summary["status"] == "done"
    first = _csvs(run_dir)
    assert first == _direct(sc, to_csv)
    assert len(first) == 2 and len(set(first.values())) == 2  # the seeds differ

    # resume with everything finished: nothing runs, same bytes, same metrics
    _, again = run_scenario(sc, out=run_dir, workers=0, resume=True, **kw)
    assert sorted(again["resumed_runs"]) == sorted(r["task"] for r in summary["runs"])
    assert _csvs(run_dir) == first and again["metrics"] == summary["metrics"]

    # a run whose record is lost is run again (or recovered from its CSV) to the same bytes
    saved = json.loads((run_dir / "summary.json").read_text())
    lost = saved["runs"].pop(0)["task"]
    (run_dir / "summary.json").write_text(json.dumps(saved))
    _, third = run_scenario(sc, out=run_dir, workers=0, resume=True, **kw)
    assert third["status"] == "done" and _csvs(run_dir) == first
    assert lost in {r["task"] for r in third["runs"]}

    # report-only: nothing runs; a missing run makes it partial
    (run_dir / "curves" / f"{lost}.csv").unlink()
    saved = json.loads((run_dir / "summary.json").read_text())
    saved["runs"] = [r for r in saved["runs"] if r["task"] != lost]
    (run_dir / "summary.json").write_text(json.dumps(saved))
    _, rep = run_scenario(sc, out=run_dir, report_only=True, **kw)
    assert rep["status"] == "partial" and rep["missing_runs"] == [lost]
    assert not (run_dir / "curves" / f"{lost}.csv").exists()


def test_sweep_csvs_are_the_curve_kinds_bytes_and_resume_keeps_them(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(CURVE)
    sc = load_scenario(path)
    grid = parse_grid("bins=8,12")
    kw = {"show_progress": False, "workers": 0}
    run_dir, summary = run_sweep(sc, grid, out=tmp_path / "sw", **kw)
    first = _csvs(run_dir)
    assert len(first) == 4 and summary["status"] == "done"
    # the bins=12 cells are exactly the scenario's own runs (same config, same seeds)
    direct = _direct(sc, lambda v: curve_csv_bytes(v["rows"]))
    assert first["c1-seed0.csv"] == direct["tabular-seed0.csv"]
    assert first["c1-seed1.csv"] == direct["tabular-seed1.csv"]

    _, again = run_sweep(sc, grid, out=run_dir, resume=True, **kw)
    assert len(again["resumed_runs"]) == 4 and _csvs(run_dir) == first
    assert again["ranking"] == summary["ranking"]
    lines = (run_dir / "runs.jsonl").read_text().splitlines()
    (run_dir / "runs.jsonl").write_text("\n".join(lines[1:]) + "\n")  # one record lost
    _, rep = run_sweep(sc, grid, out=run_dir, report_only=True, **kw)
    assert rep["status"] == "partial" and len(rep["missing_runs"]) == 1


def test_gym_command_csvs_are_train_gyms_bytes_and_resume_keeps_them(tmp_path, capsys):
    pytest.importorskip("gymnasium")
    from navbot.cli import main
    from navbot.experiments.gym_kind import curve_csv
    from navbot.gym_brain import train_gym

    out = tmp_path / "gym"
    base = ["gym", "MountainCar-v0", "--steps", "300", "--eval-every", "150"]
    base += ["--eval-episodes", "2", "--set", "learner=tabular", "--set", "bins=12"]
    base += ["--seeds", "2", "--seed", "5", "--quiet", "--out", str(out)]
    assert main(base) == 0
    cfg = {"learner": "tabular", "learner_config": {"bins": 12}}
    for seed in (5, 6):  # the command's bytes are train_gym's curve, nothing lost on the way
        run = train_gym("MountainCar-v0", 300, seed, 150, 2, config=cfg)
        want = curve_csv(run.curve, lineterminator="\r\n")
        assert (out / f"seed{seed}" / "curve.csv").read_bytes() == want
    first = {p: p.read_bytes() for p in sorted(out.glob("seed*/curve.csv"))}
    summary = json.loads((out / "summary.json").read_text())
    kept = (out / "seed5" / "summary.json").read_bytes()  # wall times: a re-run rewrites it
    (out / "seed6" / "curve.csv").unlink()
    capsys.readouterr()
    assert main([*base, "--resume"]) == 0
    assert {p: p.read_bytes() for p in sorted(out.glob("seed*/curve.csv"))} == first
    assert (out / "seed5" / "summary.json").read_bytes() == kept
    assert main([*base, "--report-only"]) == 0
    again = json.loads((out / "summary.json").read_text())
    assert again["tail_mean_return"] == summary["tail_mean_return"]
    assert again["seeds"] == [5, 6]
    (out / "seed5" / "summary.json").unlink()
    assert main([*base, "--report-only"]) == 1
    assert "seeds [5] not on disk" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["missing_seeds"] == [5]
    assert main([*base[:-2], "--resume"]) == 2  # --resume needs --out
