import csv

import pytest

from navbot.cli import main


def test_train_writes_curve(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "train",
            "mountain-car",
            "--learner",
            "tabular",
            "--steps",
            "2000",
            "--eval-every",
            "1000",
            "--seed",
            "1",
            "--set",
            "bins=20",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    rows = list(csv.DictReader(open(out / "curve.csv")))
    assert [int(r["learning_steps"]) for r in rows] == [0, 1000, 2000]
    assert (out / "curve.png").stat().st_size > 1000
    assert str(out / "curve.csv") in capsys.readouterr().out


def test_unknown_option_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", "mountain-car", "--stpes", "10"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --stpes" in capsys.readouterr().err


def test_bad_values(capsys):
    with pytest.raises(SystemExit):
        main(["train", "mountain-car", "--steps", "-5"])
    assert "positive integer" in capsys.readouterr().err
    rc = main(["train", "mountain-car", "--steps", "10", "--set", "alpha=7"])
    assert rc == 2 and "alpha" in capsys.readouterr().err


def test_optimum_command_on_small_grid(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NAVBOT_CACHE", str(tmp_path))
    assert main(["optimum", "mountain-car", "--grid", "151"]) == 0
    out = capsys.readouterr().out
    assert "mean" in out and "cached in" in out
    assert list(tmp_path.glob("optimum-mountain-car-*.json"))
    assert main(["optimum", "mountain-car", "--grid", "151"]) == 0  # from the cache
