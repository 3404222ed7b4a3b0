"""Experiments: the training loop, and (built on it) the multi-seed harness and scenarios."""

from navbot.experiments.loop import CURVE_FIELDS, train_run

__all__ = ["CURVE_FIELDS", "train_run"]
