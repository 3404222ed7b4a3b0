"""The experiment harness: determinism, scenario validation, metrics, backends."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from navbot.experiments import metrics as M
from navbot.experiments.backends import LocalBackend, make_backend
from navbot.experiments.claims import render_claims
from navbot.experiments.runner import read_curve_csv, run_scenario
from navbot.experiments.scenario import ScenarioError, load_scenario

TINY = """
name = "tiny"
seeds = 2
steps = 2000
eval_every = 500
eval_grid = 10
eval_cap = 200
optimum = { enabled = false }
schedule = { kind = "reversal", every = 4 }
dense_eval = { after = 2, every = 1 }

[learners.tabular]
config = { bins = 20, epsilon = 0.1 }

[learners.coarse]
learner = "tabular"
steps = 1500
config = { bins = 8 }

[expect]
learner.tabular.final_mean_steps_below = 201

[[claims]]
text = "finer is no worse"
figure = "Fig. X"
paper = "no worse"
holds_if = { learner.tabular.final_mean_steps_below = "coarse*10" }
"""


def write(tmp_path: Path, text: str, name: str = "x.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("NAVBOT_CACHE", str(tmp_path_factory.getbasetemp() / "navbot-cache"))


# -- determinism ----------------------------------------------------------------------------
def csv_bytes(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run_dir / "curves").glob("*.csv"))}


def test_same_seed_same_csv_bytes_serial_and_parallel(tmp_path):
    sc = load_scenario(write(tmp_path, TINY))
    a, sa = run_scenario(sc, out=tmp_path / "a", workers=0, show_progress=False)
    kw = {"show_progress": False, "make_plots": False}
    b, _ = run_scenario(sc, out=tmp_path / "b", workers=0, **kw)
    c, _ = run_scenario(sc, out=tmp_path / "c", workers=2, **kw)
    ca, cb, cc = csv_bytes(a), csv_bytes(b), csv_bytes(c)
    assert sorted(ca) == [
        "coarse-seed0.csv",
        "coarse-seed1.csv",
        "tabular-seed0.csv",
        "tabular-seed1.csv",
    ]
    assert ca == cb == cc
    assert ca["tabular-seed0.csv"] != ca["tabular-seed1.csv"]  # seeds do differ
    assert b"wall" not in ca["tabular-seed0.csv"]
    # the summary carries what the CSV must not: wall time, versions, the config
    s = json.loads((a / "summary.json").read_text())
    assert s["status"] == "done" and s["seeds"] == [0, 1]
    assert all(r["wall_seconds"] > 0 for r in s["runs"])
    assert {"python", "numpy", "navbot"} <= set(s["versions"])
    assert s["scenario"]["spec"]["learners"]["coarse"]["steps"] == 1500
    rows = read_curve_csv(a / "curves" / "coarse-seed0.csv")
    assert rows[-1]["learning_steps"] == 1500 and rows[0]["learning_steps"] == 0
    # dense evaluations after the reversals at episodes 4, 8, ... (every episode, 2 after)
    rows = read_curve_csv(a / "curves" / "tabular-seed0.csv")
    eps = {r["episodes"] for r in rows}
    assert {4, 5, 6, 8, 9, 10} <= eps
    assert sa["expect"][0]["ok"] is True
    assert (a / "curves.png").stat().st_size > 0 and (a / "recovery.png").exists()
    table = render_claims([a])
    assert "| finer is no worse |" in table and "| yes |" in table


def test_resume_keeps_finished_runs(tmp_path):
    sc = load_scenario(write(tmp_path, TINY.replace("seeds = 2", "seeds = 1")))
    kw = {"show_progress": False, "make_plots": False, "workers": 0}
    a, _ = run_scenario(sc, out=tmp_path / "a", **kw)
    before = csv_bytes(a)
    (a / "curves" / "coarse-seed0.csv").unlink()
    _, p = run_scenario(sc, out=tmp_path / "a", report_only=True, **kw)
    assert p["status"] == "partial" and p["missing_runs"] == ["coarse-seed0"]
    assert list(p["metrics"]) == ["tabular"]
    _, s = run_scenario(sc, out=tmp_path / "a", resume=True, **kw)
    assert s["resumed_runs"] == ["tabular-seed0"]
    assert csv_bytes(a) == before and len(s["runs"]) == 2 and s["status"] == "done"
    # CSVs without their records (another seed count, a stopped run) are picked up too
    sc3 = load_scenario(write(tmp_path, TINY.replace("seeds = 2", "seeds = 1"), "z.toml"), seeds=2)
    _, s3 = run_scenario(sc3, out=tmp_path / "a", report_only=True, **kw)
    assert sorted(s3["resumed_runs"]) == ["coarse-seed0", "tabular-seed0"]
    assert s3["missing_runs"] == ["tabular-seed1", "coarse-seed1"]
    # a changed setup is not resumed
    sc2 = load_scenario(
        write(
            tmp_path,
            TINY.replace("seeds = 2", "seeds = 1").replace("bins = 20", "bins = 21"),
            "y.toml",
        )
    )
    _, s2 = run_scenario(sc2, out=tmp_path / "a", resume=True, **kw)
    assert s2["resumed_runs"] == ["coarse-seed0"]


def test_seeds_override_and_quick(tmp_path):
    p = write(tmp_path, TINY + "\n[quick]\nsteps = 500\nseeds = 1\n")
    q = load_scenario(p, quick=True)
    assert q.spec["seeds"] == [0]
    assert q.spec["learners"]["tabular"]["steps"] == 500
    assert q.spec["learners"]["coarse"]["steps"] == 1500  # its own budget wins
    assert q.expect == []  # quick mode has its own [quick.expect]
    assert load_scenario(p, seeds=4).spec["seeds"] == [0, 1, 2, 3]
    assert load_scenario(p, quick=True, seeds=3).spec["seeds"] == [0, 1, 2]


# -- validation -----------------------------------------------------------------------------
BASE = """
steps = 1000
[learners.tabular]
"""


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            BASE + 'config = { alpha = "abc" }\n',
            'x.toml: learners.tabular.config.alpha: expected a number in (0, 1], got "abc"',
        ),
        (BASE + "config = { bins = 2.5 }\n", "learners.tabular.config.bins: expected an integer"),
        (
            BASE + "config = { nope = 1 }\n",
            "learners.tabular.config.nope: expected one of the keys",
        ),
        (
            BASE + "config = { alpha = 7.0 }\n",
            "learners.tabular.config.alpha: expected a number in (0, 1], got 7.0",
        ),
        (BASE + "stepz = 3\n", "x.toml: learners.tabular.stepz: expected one of the keys"),
        ("stpes = 1\n" + BASE, "x.toml: stpes: expected one of the keys"),
        ("seeds = 0\n" + BASE, "x.toml: seeds: expected an integer count in [1, 10000]"),
        (
            'eval_every = "often"\n' + BASE,
            'x.toml: eval_every: expected an integer >= 1, got "often"',
        ),
        ('world = "moon"\n' + BASE, "x.toml: world: expected one of"),
        ('schedule = { kind = "wobble" }\n' + BASE, "x.toml: schedule: expected a valid schedule"),
        ('schedule = { kind = "reversal", every = 0 }\n' + BASE, "x.toml: schedule:"),
        ("[learners.tabular]\n", "x.toml: learners.tabular.steps: expected a budget"),
        ("steps = 10\n", "x.toml: learners: expected a table of learners"),
        (
            BASE + "[quick]\nsteps = -1\n",
            "x.toml: quick.steps: expected an integer in [1, 10000000000], got -1",
        ),
        (
            BASE + "[expect]\nlearner.tabluar.final_mean_steps_below = 1\n",
            "x.toml: expect.learner.tabluar: expected a learner label of this scenario",
        ),
        (
            BASE + "[expect]\nlearner.tabular.speed_below = 1\n",
            "x.toml: expect.learner.tabular.speed_below: expected <metric>_below",
        ),
        (
            BASE + '[expect]\nlearner.tabular.final_mean_steps_below = "hedger"\n',
            "x.toml: expect.learner.tabular.final_mean_steps_below: expected a number or",
        ),
        (BASE + '[[claims]]\ntext = "t"\n', "x.toml: claims[0].holds_if: expected at least one"),
        ('kind = "poem"\n' + BASE, "x.toml: kind: expected one of ["),
        ("steps = [1\n", "x.toml: not valid TOML"),
    ],
)
def test_malformed_scenarios_name_file_field_and_form(tmp_path, text, expected):
    p = write(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    assert expected in str(exc.value)
    assert str(p) in str(exc.value)


def test_missing_file_and_unknown_learner(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.toml")
    p = write(tmp_path, 'steps = 5\n[learners.x]\nlearner = "no-such-learner"\n')
    with pytest.raises(ScenarioError, match=r"learners\.x\.learner: expected a registered learner"):
        load_scenario(p)


def test_cli_reports_scenario_errors(tmp_path, capsys):
    from navbot.cli import main

    p = write(tmp_path, BASE + 'config = { alpha = "abc" }\n')
    assert main(["run", str(p)]) == 2
    assert "learners.tabular.config.alpha" in capsys.readouterr().err


# -- metrics on synthetic curves --------------------------------------------------------------
def rows(points):
    """(steps, episodes, amplitude, mean) tuples -> curve rows."""
    return [
        {"learning_steps": s, "episodes": e, "amplitude": a, "mean_steps": m, "success": 1.0}
        for s, e, a, m in points
    ]


def test_recovery_after_reversals():
    curve = rows(
        [
            (0, 0, 1, 300),
            (900, 90, 1, 60),
            (1000, 100, 1, 50),  # level before the reversal at episode 100
            (1100, 100, -1, 400),  # mid-episode 100: already the new engine
            (1300, 110, -1, 200),
            (1600, 120, -1, 56),  # 56 > 55 = 50 * 1.1: not yet
            (1800, 130, -1, 54),  # recovered 30 episodes after
            (2000, 200, -1, 52),  # level before the reversal at 200
            (2200, 210, 1, 300),
            (2500, 260, 1, 100),  # never recovered before the end
        ]
    )
    rec = M.recovery_after_changes(curve, [100, 200], n_before=1)
    assert [r["episode"] for r in rec] == [100, 200]
    assert rec[0]["level_before"] == 50 and rec[0]["recovery_episodes"] == 30
    assert rec[0]["worst_after"] == 400 and rec[0]["resolution_episodes"] == 10
    assert rec[1]["level_before"] == 52 and rec[1]["recovery_episodes"] is None
    # the default level before is the median of the last three old-engine evaluations
    rec3 = M.recovery_after_changes(curve, [100])
    assert rec3[0]["level_before"] == 60 and rec3[0]["recovery_episodes"] == 20
    assert M.aggregate([30, None, 10]) == {
        "median": 30.0,
        "min": 10.0,
        "max": None,
        "n": 3,
        "n_missing": 1,
    }


def test_drift_ratio_final_auc_and_level():
    flat = rows([(0, 0, 1, 100), (100, 10, 1, 100), (200, 20, 1, 100)])
    drifting = rows([(0, 0, 1, 100), (100, 10, 0.5, 150), (200, 20, 1, 100)])
    # trapezoids: (125 + 125) / 2 = 125 average vs 100
    assert M.area_under_curve(drifting) == pytest.approx(125.0)
    assert M.drift_ratio(drifting, flat) == pytest.approx(1.25)
    assert M.drift_ratio(drifting, flat, from_episode=10) == pytest.approx(1.25)
    assert M.drift_ratio(flat, flat) == 1.0
    c = rows([(0, 0, 1, 400), (10, 1, 1, 200), (90, 9, 1, 60), (100, 10, 1, 50)])
    assert M.final_level(c, 0.1) == pytest.approx(55.0)  # steps >= 90
    assert M.final_level(c, 0.0) == 50.0
    assert M.steps_to_level(c, 60) == 90 and M.steps_to_level(c, 10) is None
    with pytest.raises(ValueError, match="ordered"):
        M.final_level(list(reversed(c)))
    with pytest.raises(ValueError, match="no evaluation"):
        M.drift_ratio(flat, flat, from_episode=99)
    assert math.isfinite(M.area_under_curve(c[:1]))


# -- backends ---------------------------------------------------------------------------------
def flaky(task: dict, report) -> dict:
    """Fails on demand: ``fail`` always, ``once`` on the first attempt (marker file)."""
    report(0.5)
    if task.get("fail"):
        raise RuntimeError(f"task {task['n']} always fails")
    marker = task.get("once")
    if marker and not Path(marker).exists():
        Path(marker).write_text("x")
        raise RuntimeError("first attempt fails")
    return {"n": task["n"] * 2}


@pytest.mark.parametrize("workers", [0, 2])
def test_backend_failures_are_per_task_and_retries_bounded(tmp_path, workers):
    seen = []
    with LocalBackend(flaky, workers=workers, retries=1) as be:
        be.submit("ok", {"n": 1})
        be.submit("bad", {"n": 2, "fail": True})
        be.submit("once", {"n": 3, "once": str(tmp_path / f"m{workers}")})
        with pytest.raises(ValueError, match="duplicate task id"):
            be.submit("ok", {"n": 9})
        results = {r.task_id: r for r in be.results(on_progress=lambda t, f: seen.append(t))}
    assert set(results) == {"ok", "bad", "once"}
    assert results["ok"].ok and results["ok"].value == {"n": 2} and results["ok"].attempts == 1
    assert not results["bad"].ok and results["bad"].attempts == 2
    assert "always fails" in results["bad"].error
    assert results["once"].ok and results["once"].attempts == 2
    # progress is best effort across processes (queue feeder threads); exact in-process
    assert set(seen) <= {"ok", "bad", "once"}
    if workers == 0:
        assert "ok" in seen


def test_backend_registry_and_arguments():
    with pytest.raises(ValueError, match="unknown backend 'nope'"):
        make_backend("nope", flaky)
    with pytest.raises(ValueError, match="workers must be"):
        LocalBackend(flaky, workers=-1)
    with pytest.raises(ValueError, match="retries must be"):
        LocalBackend(flaky, retries=-2)
