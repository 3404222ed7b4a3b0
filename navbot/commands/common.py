"""Argument helpers shared by subcommands."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

__all__ = ["positive_int", "nonnegative_int", "parse_overrides", "write_rows_csv"]


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    return _int_at_least(text, 1, "a positive integer")


def nonnegative_int(text: str) -> int:
    return _int_at_least(text, 0, "an integer >= 0")


def parse_overrides(items: list[str] | None) -> dict:
    """``["alpha=0.3", "bins=50"]`` -> ``{"alpha": 0.3, "bins": 50}`` (values parsed as JSON)."""
    out: dict = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        key, text = item.split("=", 1)
        try:
            out[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            out[key.strip()] = text
    return out


def write_rows_csv(path: Path, rows: list[dict], fields) -> None:
    """Write ``rows`` (dicts) as CSV with the columns ``fields``, creating the folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        w.writeheader()
        for row in rows:
            w.writerow({k: row[k] for k in fields})
