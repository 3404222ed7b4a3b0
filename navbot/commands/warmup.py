"""``navbot warmup``: compile the numba kernels into the disk cache, once, before a game."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "warmup",
        help="compile the learners' kernels into the cache now (10-30 s once; later runs load)",
        description="Compile (or load) every numba kernel the learners use, so that no "
        "later run or game stalls on its first step. Safe to run any time.",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from navbot.warmup import warmup

    status = warmup(verbose=True)
    return 1 if status["error"] else 0
