"""The ``navbot`` command line. Each subcommand lives in its own module under
``navbot.commands`` and registers itself through ``register(subparsers)``."""

from __future__ import annotations

import argparse
import importlib
import sys

from navbot.extras import MissingExtra

__all__ = ["main", "build_parser"]

COMMAND_MODULES = [
    "navbot.commands.run",
    "navbot.commands.optimum",
    "navbot.commands.train",
    "navbot.commands.bench",
    "navbot.commands.gym",
    "navbot.commands.sweep",
    "navbot.commands.serve",
    "navbot.commands.warmup",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="navbot",
        description="Case-based continuous reinforcement learning for bot navigation.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, MissingExtra) as exc:
        print(f"navbot {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
