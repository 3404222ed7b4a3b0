"""Scenario expectations: a metric a run never computed fails its check."""

from navbot.experiments.checks import Check, evaluate_check

RESULTS = {"metrics": {"a": {"steps_to": {"median": None}, "success": {"median": 0.9}}}}


def test_a_metric_never_reached_ranks_as_infinity():
    assert evaluate_check(Check("a", "steps_to", "below", 10.0), RESULTS)["ok"] is False
    assert evaluate_check(Check("a", "steps_to", "above", 10.0), RESULTS)["ok"] is True
    assert evaluate_check(Check("a", "success", "above", 0.5), RESULTS)["ok"] is True


def test_a_metric_the_run_never_computed_fails_and_says_why():
    for op in ("above", "below"):
        r = evaluate_check(Check("a", "success_gain", op, 0.3), RESULTS)
        assert r["ok"] is False
        assert "no metric 'success_gain'" in r["why"] and "success" in r["why"]
    r = evaluate_check(Check("a", "success", "above", None, ref_label="b"), RESULTS)
    assert r["ok"] is None  # no run of b: not evaluated, as before
    two = {"metrics": {**RESULTS["metrics"], "b": {"steps_to": {"median": 5.0}}}}
    r = evaluate_check(Check("a", "success", "above", None, ref_label="b"), two)
    assert r["ok"] is False and "'b' has no metric 'success'" in r["why"]
