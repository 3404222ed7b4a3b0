"""``navbot bench NAME``: run one benchmark module from ``navbot.bench``.

Each benchmark module provides ``add_arguments(parser)`` (optional) and ``run(args) -> int``.
"""

from __future__ import annotations

import importlib

BENCHES = {
    "optimum": "navbot.bench.optimum",
    "brain": "navbot.bench.brain",
    "arena": "navbot.bench.arena",
    "hill": "navbot.bench.hill",
    "sweep": "navbot.bench.sweep",
    "casebase": "navbot.bench.casebase",
    "learners": "navbot.bench.learners",
    "serve": "navbot.bench.serve",
    "scenario-fuzz": "navbot.bench.scenario_fuzz",
    "soak": "navbot.bench.soak",
    "fuzz": "navbot.bench.fuzz",
    "dqn": "navbot.bench.dqn",
}


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks that print side-by-side ratios")
    bsub = p.add_subparsers(dest="bench", required=True, metavar="BENCH")
    for name, module in BENCHES.items():
        mod = importlib.import_module(module)
        bp = bsub.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0])
        if hasattr(mod, "add_arguments"):
            mod.add_arguments(bp)
        bp.set_defaults(func=mod.run)
