"""The Ray backend: same bytes as the local backend, bounded retries, per-task failures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from navbot.cli import main  # noqa: E402
from navbot.experiments.backends import make_backend  # noqa: E402
from navbot.experiments.ray_backend import RayBackend  # noqa: E402
from navbot.experiments.runner import run_scenario  # noqa: E402
from navbot.experiments.scenario import load_scenario  # noqa: E402
from navbot.experiments.sweep import load_sweep, parse_grid, run_sweep  # noqa: E402

TINY = """
name = "tiny"
seeds = 2
steps = 600
eval_every = 300
eval_grid = 4
eval_cap = 60
optimum = { enabled = false }

[learners.tab]
learner = "tabular"
config = { bins = 8 }

[learners.coarse]
learner = "tabular"
config = { bins = 4, alpha = 0.2 }
"""


@pytest.fixture(scope="module", autouse=True)
def ray_session():
    # one Ray for the module: backends see it initialized, use it and leave it running
    ray.init(
        address="local",  # never join a cluster someone started on this machine
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        logging_level="WARNING",
        object_store_memory=80 * 1024**2,
    )
    yield
    ray.shutdown()


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("NAVBOT_CACHE", str(tmp_path_factory.getbasetemp() / "navbot-cache"))


def csv_bytes(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((run_dir / "curves").glob("*.csv"))}


def test_ray_and_local_backends_write_identical_run_folders(tmp_path, capsys):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    local, _ = run_scenario(
        load_scenario(p), out=tmp_path / "local", workers=0, show_progress=False
    )
    code = main(
        ["run", str(p), "--backend", "ray", "--out", str(tmp_path / "ray"), "--no-progress"]
    )
    assert code == 0, capsys.readouterr().err
    a, b = csv_bytes(local), csv_bytes(tmp_path / "ray")
    assert sorted(a) == ["coarse-seed0.csv", "coarse-seed1.csv", "tab-seed0.csv", "tab-seed1.csv"]
    assert a == b
    s = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert s["status"] == "done" and s["backend"]["name"] == "ray"
    assert sorted(r["task"] for r in s["runs"]) == sorted(k.removesuffix(".csv") for k in a)
    assert ray.is_initialized()  # the backend did not shut down a Ray it did not start


def _flaky_fn(marker_dir: str):
    """A task function that fails in several ways, remembering attempts in files."""

    def fn(task: dict, report) -> dict:
        import os

        report(0.5)
        mark = Path(marker_dir) / task["name"]
        first = not mark.exists()
        mark.touch()
        if task["name"] == "raises":
            raise ValueError(f"bad setting {task['x']}")
        if task["name"] == "flaky" and first:
            raise RuntimeError("transient")
        if task["name"] == "dies" and first:
            os._exit(1)  # the worker process dies mid-task
        if task["name"] == "always-dies":
            os._exit(1)
        return {"x2": 2 * task["x"]}

    return fn


def test_failing_tasks_are_retried_then_reported_and_the_others_kept(tmp_path):
    seen: list[tuple[str, float]] = []
    names = ["ok-a", "raises", "flaky", "dies", "always-dies", "ok-b"]
    with make_backend("ray", _flaky_fn(str(tmp_path)), retries=2) as be:
        assert isinstance(be, RayBackend)
        for i, name in enumerate(names):
            be.submit(name, {"name": name, "x": i})
        with pytest.raises(ValueError, match="duplicate task id 'ok-a'"):
            be.submit("ok-a", {})
        results = {}

        def on_progress(task_id: str, f: float) -> None:
            assert task_id not in results
            seen.append((task_id, f))

        for res in be.results(on_progress=on_progress):
            results[res.task_id] = res
    assert sorted(results) == sorted(names)
    assert results["ok-a"].ok and results["ok-a"].value == {"x2": 0}
    assert results["ok-b"].ok and results["ok-b"].value == {"x2": 10}
    assert results["ok-a"].attempts == 1
    r = results["raises"]
    assert not r.ok and r.attempts == 3 and r.value is None
    assert "ValueError: bad setting 1" in r.error and "test_ray.py" in r.error
    assert results["flaky"].ok and results["flaky"].attempts == 2
    assert results["dies"].ok and results["dies"].attempts == 2
    r = results["always-dies"]
    assert not r.ok and r.attempts == 3 and "died" in r.error.lower()
    # progress: every task was seen running before its result, and never after it
    assert {t for t, _ in seen} == set(names)


@pytest.mark.slow
def test_sweep_on_ray_matches_local(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    sc, st = load_sweep(p, seeds=1)
    grid = parse_grid("alpha=0.2,0.6;bins=4,8")
    kw = {"learner": "tab", "settings": st, "show_progress": False}
    a, sa = run_sweep(sc, grid, out=tmp_path / "a", workers=0, **kw)
    b, sb = run_sweep(sc, grid, out=tmp_path / "b", backend="ray", **kw)
    assert csv_bytes(a) == csv_bytes(b) and len(csv_bytes(a)) == 4
    assert sa["ranking"] == sb["ranking"]
    assert (b / "heatmap.png").exists()


def test_ray_backend_validates_its_arguments():
    fn = _flaky_fn("/nonexistent")
    with pytest.raises(ValueError, match="workers must be an integer >= 0, got -1"):
        RayBackend(fn, workers=-1)
    with pytest.raises(ValueError, match="address must be a non-empty string, got ''"):
        RayBackend(fn, address="")
    with pytest.raises(ValueError, match="retries must be an integer >= 0, got -2"):
        RayBackend(fn, retries=-2)
