"""Where the experiment harness used to live; its parts now have a module each.

``harness`` (the task runner and ``run_scenario``), ``curve`` (the "curve" kind and its
CSVs), ``curve_metrics``, ``curve_plots`` and ``checks``. The names below stay importable
from here for existing callers.
"""

from navbot.experiments.checks import evaluate_check, metric_value
from navbot.experiments.curve import CSV_FIELDS, CURVE, CurveKind, curve_csv_bytes, read_curve_csv
from navbot.experiments.harness import default_run_dir, run_scenario, versions

__all__ = [
    "CURVE",
    "CurveKind",
    "run_scenario",
    "CSV_FIELDS",
    "read_curve_csv",
    "curve_csv_bytes",
    "versions",
    "default_run_dir",
    "evaluate_check",
    "metric_value",
]
