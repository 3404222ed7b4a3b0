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


QUICK_SCENARIO = """
name = "tiny-claims"
seeds = 1
steps = 1500
eval_every = 500
eval_grid = 8
eval_cap = 100
optimum = { enabled = false }

[learners.tabular]
config = { bins = 10 }

[quick]
steps = 1000

[[claims]]
text = "tabular reaches the goal in under 2 steps"
figure = "Fig. X"
paper = "impossible"
holds_if = { learner.tabular.final_mean_steps_below = 2 }
"""


def test_quick_run_writes_claims_md_and_judges_nothing(tmp_path, capsys, monkeypatch):
    import json
    import re

    from navbot.experiments.claims import write_claims

    monkeypatch.setenv("NAVBOT_CACHE", str(tmp_path / "cache"))
    sc = tmp_path / "tiny.toml"
    sc.write_text(QUICK_SCENARIO)
    out = tmp_path / "run"
    argv = ["run", str(sc), "--quick", "--out", str(out), "--workers", "0", "--no-progress"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert not re.search(r"\bno\b", printed, re.IGNORECASE), printed
    md = (out / "claims.md").read_text()
    assert "not judged: quick budget" in md and "without --quick" in md
    assert "claims.md" in printed
    # the same run judged as a full one: the impossible claim fails
    summary = json.loads((out / "summary.json").read_text())
    summary["scenario"]["quick"] = False
    (out / "summary.json").write_text(json.dumps(summary))
    assert "| **no** |" in write_claims(out).read_text()


def test_gym_threshold_option_and_no_threshold_wording(tmp_path, capsys):
    pytest.importorskip("gymnasium")
    base = ["gym", "Pendulum-v1", "--steps", "200", "--eval-every", "200", "--quiet"]
    base += ["--eval-episodes", "2", "--set", "learner=tabular"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "no reward threshold" in out and "None" not in out
    assert main([*base, "--threshold", "-5000", "--out", str(tmp_path / "b")]) == 0
    assert "reward threshold -5000.0: reached at 0 env steps" in capsys.readouterr().out


def test_help_shows_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = capsys.readouterr().out
    assert "(default: case-based)" in text and "(default: 100000)" in text


def test_progress_line_has_units_no_nan_and_no_repeats():
    import io

    from navbot.progress import Progress

    out = io.StringIO()  # not a terminal: one line per change
    p = Progress(4000, "fig2", out, unit="runs", per=1000)
    p.update(0, force=True, finished=0)
    p.update(0, force=True, finished=0)  # nothing new: no second line
    p.update(3999, force=True, finished=3)
    p.close(finished=4)
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and "nan" not in out.getvalue()
    assert "0/4 runs" in lines[0] and "3.9/4 runs" in lines[1] and " 99%" in lines[1]
    assert "4/4 runs" in lines[2] and "100%" in lines[2]


def test_gym_note_when_set_fields_drop_the_default_preset():
    from navbot.commands.gym import _brain_config, _preset_note

    def note(overrides, env="MountainCar-v0"):
        return _preset_note(env, _brain_config(env, overrides), overrides)

    text = note({"gamma": 0.9})
    assert "gamma" in text and "--set preset=planning" in text
    assert note({}) == ""  # nothing set: the default preset applies
    assert note({"preset": "planning", "gamma": 0.9}) == ""
    assert note({"preset": "", "gamma": 0.9}) == ""  # the field defaults, asked for
    assert note({"learner": "tabular", "bins": 20}) == ""  # not the case-based learner
    # its env config already starts from the field defaults: --set drops no preset
    assert note({"gamma": 0.9}, env="MountainCarContinuous-v0") == ""
