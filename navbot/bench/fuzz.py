"""Fuzz NavBrain at the issue-14 floor sizes: hostile calls and mutated save files.

Runs ``navbot.fuzz.fuzz_calls`` until at least ``--inputs`` calls were made and
``navbot.fuzz.fuzz_files`` until at least ``--files`` mutated files were loaded, in
batches of hypothesis examples with successive seeds, then prints the counts: hangs,
non-ValueError escapes, state changes after an error and code executions must all be 0
(exit status 1 otherwise, with the first failures listed). Needs hypothesis.
"""

from __future__ import annotations

import time

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("--inputs", type=int, default=10_000, help="at least this many calls")
    p.add_argument("--files", type=int, default=5_000, help="at least this many mutated files")
    p.add_argument("--batch", type=int, default=500, help="hypothesis examples per batch")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds before a call is a hang")
    p.add_argument("--seed", type=int, default=0)


def _until(fn, target: int, batch: int, seed: int, label: str, **kw):
    from navbot.fuzz import FuzzCounts
    from navbot.progress import Progress

    total, s, prog = FuzzCounts(), seed, Progress(target, label)
    while total.inputs < target:
        c = fn(batch, s, **kw)
        for k in ("inputs", "ok", "value_errors", "hangs", "escapes", "changed", "executed"):
            setattr(total, k, getattr(total, k) + getattr(c, k))
        total.failures += c.failures
        s += 1
        prog.update(total.inputs, bad=total.bad)
    prog.close(bad=total.bad)
    return total, s - seed


def run(args) -> int:
    try:
        from navbot.fuzz import fuzz_calls, fuzz_files, make_brains
    except ImportError as exc:
        print(f"navbot bench fuzz needs hypothesis (pip install 'navbot[test]'): {exc}")
        return 2
    t0 = time.perf_counter()
    brains = make_brains(args.seed)
    calls, nb = _until(fuzz_calls, args.inputs, args.batch, args.seed, "calls", brains=brains,
                       timeout=args.timeout)  # fmt: skip
    t1 = time.perf_counter()
    files, nf = _until(fuzz_files, args.files, args.batch, args.seed, "files", brains=brains,
                       timeout=args.timeout)  # fmt: skip
    t2 = time.perf_counter()
    print(f"navbot bench fuzz (seed {args.seed}, {len(brains)} brains: every learner, "
          f"discrete and box actions; a hang is a call over {args.timeout:g} s)")  # fmt: skip
    print(calls.line(f"calls ({nb} batches of {args.batch} examples, {t1 - t0:.0f} s)"))
    print(files.line(f"save files ({nf} batches of {args.batch} examples, {t2 - t1:.0f} s)"))
    for f in (calls.failures + files.failures)[:20]:
        print("  " + f)
    return 1 if calls.bad or files.bad else 0
