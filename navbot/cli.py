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


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default unless there is none (None, False) or the help text names it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is None or action.default is False or "default" in text:
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """Every subcommand's --help shows the defaults."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    except BrokenPipeError:  # `navbot ... | head`: stop quietly, like other tools
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except (ValueError, MissingExtra) as exc:
        print(f"navbot {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
