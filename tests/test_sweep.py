"""Parameter sweeps: grid parsing and its errors, learner resolution, ranking, streaming."""

from __future__ import annotations

import csv
import gc
import json
import subprocess
import sys
import weakref
from pathlib import Path

import pytest

from navbot.cli import main
from navbot.experiments import backends as B
from navbot.experiments.scenario import ScenarioError
from navbot.experiments.sweep import (
    SweepSettings,
    load_sweep,
    parse_grid,
    resolve_learner,
    run_sweep,
    typed_grid,
)
from navbot.learners.case_based import CaseBasedConfig
from navbot.learners.tabular import TabularConfig

TINY = """
name = "tiny"
seeds = 2
steps = 400
eval_every = 200
eval_grid = 4
eval_cap = 60
optimum = { enabled = false }

[learners.tab]
learner = "tabular"
config = { bins = 8 }
"""

TWO = (
    TINY
    + """
[learners.coarse]
learner = "tabular"
config = { bins = 4 }

[learners.cb]
learner = "case-based"
"""
)


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# -- the grid -------------------------------------------------------------------------------
def test_parse_grid_cross_product_order_and_types():
    grid = parse_grid(" alpha = 0.5, 0.1 ; bins=4,8;")
    assert grid == [("alpha", ["0.5", "0.1"]), ("bins", ["4", "8"])]
    typed = typed_grid(grid, TabularConfig, "tab")
    assert typed == [("alpha", [0.5, 0.1]), ("bins", [4, 8])]
    assert isinstance(typed[1][1][0], int)
    cb = typed_grid(parse_grid("update=direct,'baird';frba=true,False"), CaseBasedConfig, "cb")
    assert cb == [("update", ["direct", "baird"]), ("frba", [True, False])]


@pytest.mark.parametrize(
    "text, words",
    [
        ("alpha", ["'alpha'", "no '='"]),
        ("=0.1", ["empty key"]),
        ("alpha=0.1;alpha=0.2", ["'alpha'", "twice"]),
        ("alpha=", ["'alpha'", "empty list"]),
        ("alpha= , ", ["'alpha'", "empty list"]),
        ("alpha=0.1,,0.2", ["'alpha'", "empty value"]),
        ("  ;  ", ["no KEY"]),
    ],
)
def test_grid_syntax_errors_name_the_key(text, words):
    with pytest.raises(ValueError) as exc:
        parse_grid(text)
    for w in words:
        assert w in str(exc.value)


@pytest.mark.parametrize(
    "text, words",
    [
        ("tau_s=0.1", ["'tau_s'", "not a setting", "'tab'", "alpha"]),
        ("alpha=fast", ["alpha='fast'", "a number"]),
        ("alpha=nan", ["alpha='nan'", "finite"]),
        ("bins=4.5", ["bins='4.5'", "an integer"]),
        ("alpha=0.5,0.50", ["'alpha'", "'0.50' twice"]),
    ],
)
def test_grid_value_errors_name_the_key_or_value(text, words):
    with pytest.raises(ValueError) as exc:
        typed_grid(parse_grid(text), TabularConfig, "tab")
    for w in words:
        assert w in str(exc.value)


def test_out_of_range_value_is_refused_before_any_run(tmp_path):
    sc, _ = load_sweep(write(tmp_path, TINY))
    with pytest.raises(
        ValueError, match=r"learners\.tab\.config\.alpha: expected a number in \(0, 1\], got 2"
    ):
        run_sweep(sc, parse_grid("alpha=0.5,2"), out=tmp_path / "o", workers=0, show_progress=False)
    assert not (tmp_path / "o").exists()


def test_learner_resolution(tmp_path):
    sc, _ = load_sweep(write(tmp_path, TWO))
    assert resolve_learner(sc, ["tau_s"]) == "cb"  # only the case-based learner has tau_s
    assert resolve_learner(sc, ["bins"], "coarse") == "coarse"
    assert resolve_learner(sc, ["tau_s"], "case-based") == "cb"  # a registry name, used once
    with pytest.raises(ValueError, match=r"several learners.*tab, coarse.*--learner"):
        resolve_learner(sc, ["alpha"])  # tabular and case-based both have alpha
    with pytest.raises(ValueError, match=r"'tabular' is the learner of several"):
        resolve_learner(sc, ["alpha"], "tabular")
    with pytest.raises(ValueError, match=r"no learner of tiny has all of the keys"):
        resolve_learner(sc, ["bins", "tau_s"])


def test_sweep_table_in_the_scenario(tmp_path):
    _, st = load_sweep(write(tmp_path, TINY))
    assert st == SweepSettings("auc", None)
    _, st = load_sweep(write(tmp_path, TINY + '[sweep]\nmetric = "steps_to_level"\nlevel = 55\n'))
    assert st == SweepSettings("steps_to_level", 55)
    for bad, word in [
        ('[sweep]\nmetric = "best"\n', 'sweep.metric: expected one of .*"best"'),
        ("[sweep]\nlevel = -1\n", "-1"),
        ("[sweep]\ngrid = 1\n", "sweep.grid"),
    ]:
        with pytest.raises(ScenarioError, match=word):
            load_sweep(write(tmp_path, TINY + bad))


def test_cli_grid_errors_exit_2_and_name_the_key(tmp_path, capsys):
    p = write(tmp_path, TINY)
    assert main(["sweep", str(p), "--grid", "alpha=0.1;alpha=0.2", "--no-progress"]) == 2
    assert "key 'alpha' is given twice" in capsys.readouterr().err
    assert main(["sweep", str(p), "--grid", "gamma=", "--no-progress"]) == 2
    assert "'gamma' has an empty list" in capsys.readouterr().err
    assert main(["sweep", str(p), "--grid", "alpha=0.1", "--address", "x:1"]) == 2
    assert "needs --backend ray" in capsys.readouterr().err


# -- running ------------------------------------------------------------------------------------
RANK = """
name = "rank"
seeds = 1
steps = 10000
eval_every = 5000
eval_grid = 5
eval_cap = 150
optimum = { enabled = false }

[sweep]
metric = "final"

[learners.tab]
learner = "tabular"
config = { bins = 10 }
"""


@pytest.mark.slow
def test_sweep_ranks_the_known_better_configuration_first(tmp_path, capsys):
    # with a step size of 0.001 the Q-table barely moves from its initial values in 10k
    # steps; 0.5 learns (final greedy mean 90 vs 118 steps here)
    p = write(tmp_path, RANK)
    out = tmp_path / "rank"
    code = main(
        ["sweep", str(p), "--grid", "alpha=0.001,0.5", "--workers", "0", "--out", str(out)]
        + ["--no-progress"]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "1. alpha=0.5" in printed and "2. alpha=0.001" in printed
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "done" and s["metric"] == "final"
    assert [e["values"]["alpha"] for e in s["ranking"]] == [0.5, 0.001]
    good, bad = s["ranking"]
    assert good["seeds"] == bad["seeds"] == 1
    assert good["median"] < bad["median"] - 10
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["alpha"] for r in rows] == ["0.5", "0.001"]
    assert float(rows[0]["final median"]) == pytest.approx(good["median"], rel=1e-5)
    md = (out / "sweep.md").read_text()
    assert "| rank | config | alpha | final median |" in md
    assert not (out / "heatmap.png").exists()  # 1-D grid: no heat map


@pytest.mark.slow
def test_two_key_grid_writes_table_heatmap_and_is_deterministic(tmp_path):
    sc, st = load_sweep(write(tmp_path, TINY), seeds=1)
    grid = parse_grid("alpha=0.2,0.5;epsilon=0,1")
    a, sa = run_sweep(sc, grid, settings=st, out=tmp_path / "a", workers=0, show_progress=False)
    b, sb = run_sweep(sc, grid, settings=st, out=tmp_path / "b", workers=2, show_progress=False)
    assert sa["configs"] == [
        {"alpha": 0.2, "epsilon": 0.0},
        {"alpha": 0.2, "epsilon": 1.0},
        {"alpha": 0.5, "epsilon": 0.0},
        {"alpha": 0.5, "epsilon": 1.0},
    ]
    names = sorted(p.name for p in (a / "curves").glob("*.csv"))
    assert names == ["c0-seed0.csv", "c1-seed0.csv", "c2-seed0.csv", "c3-seed0.csv"]
    for n in names:  # same seeds, same bytes, serial or on a process pool
        assert (a / "curves" / n).read_bytes() == (b / "curves" / n).read_bytes()
    assert [e["config"] for e in sa["ranking"]] == [e["config"] for e in sb["ranking"]]
    assert (a / "heatmap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((a / "runs.jsonl").read_text().splitlines()) == 4
    meds = [e["median"] for e in sa["ranking"]]
    assert meds == sorted(meds)


class _Rows(list):
    """A curve that can be watched with a weak reference."""


class SpyBackend(B.LocalBackend):
    """In-process backend that checks, each time the sweep asks for the next result, that
    the previous curve is already on disk and no longer referenced by anyone; task ``boom``
    fails."""

    run_dir: Path = Path()
    checked: list = []

    def __init__(self, fn, workers=0, retries=1):
        super().__init__(fn, workers=0, retries=retries)

    def results(self, on_progress=None):
        for res in super().results(on_progress):
            if res.task_id == "c1-seed1":  # inject one failure; the other runs must be kept
                res = B.TaskResult(res.task_id, res.task, False, None, "boom", 2)
                yield res
                continue
            res.value["rows"] = rows = _Rows(res.value["rows"])
            ref = weakref.ref(rows)
            del rows
            yield res
            del res
            gc.collect()
            prev = sorted(self.run_dir.glob("curves/*.csv"))
            SpyBackend.checked.append((ref() is None, len(prev)))


def test_sweep_streams_curves_to_disk_and_keeps_no_curve_in_memory(tmp_path, monkeypatch):
    monkeypatch.setitem(B.BACKENDS, "spy", SpyBackend)
    SpyBackend.run_dir = tmp_path / "spy"
    SpyBackend.checked = []
    sc, _ = load_sweep(write(tmp_path, TINY))
    d, s = run_sweep(
        sc,
        parse_grid("alpha=0.2,0.5,0.9"),
        out=tmp_path / "spy",
        backend="spy",
        show_progress=False,
    )
    # 6 runs, one failed: 5 checks, each after one more curve was written
    assert SpyBackend.checked == [(True, k) for k in range(1, 6)]
    assert s["status"] == "failed" and s["failed"] == ["c1-seed1"]
    assert len(s["runs"]) == 6 and sum(r["ok"] for r in s["runs"]) == 5
    assert all("rows" not in r for r in s["runs"])
    by = {e["config"]: e for e in s["ranking"]}
    assert by[1]["seeds"] == 1 and by[1]["failed"] == 1 and by[0]["seeds"] == 2


def test_ray_is_optional(monkeypatch):
    # navbot and the local backend import without ray; asking for ray without it is a clear
    # error that says how to install it
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "import navbot, navbot.experiments.backends as b, navbot.experiments.sweep\n"
        "assert 'ray' in b.BACKENDS\n"
        "try:\n"
        "    b.make_backend('ray', print)\n"
        "except ValueError as e:\n"
        "    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "pip install 'navbot[ray]'" in out.stdout
