"""Kernel warm-up: compile (or load from cache) the numba kernels before a game needs them.

The case-based learner's kernels are numba functions compiled on first use and cached on
disk (``cache=True``). On an empty cache that first use takes 10-30 s; with a warm cache,
loading still takes some 50 ms. ``warmup()`` pays that cost up front by driving a tiny
learner of every kind through the calls a game makes (act, act_batch, learn, explain,
save/load), so whatever kernels and signatures those calls use get compiled and cached;
it lists no kernel by name.

``warmup(background=True)`` (what ``NavBrain`` does by default) returns at once: a
child process compiles into the disk cache (sharing no GIL with the game) and a daemon
thread then loads the kernels. Until that is done, the Python code that calls a kernel
calls its plain-Python original instead: the same code on the same arrays, so results
are bit-identical (tested), at well under a millisecond a call on a small case base
instead of a compile stall. Then calls go back to the compiled kernels.

Cache location: numba's own, next to the sources (``__pycache__``), or, when that folder
is not writable (an installed package), ``$NAVBOT_CACHE/numba`` (default
``~/.cache/navbot/numba``). ``NUMBA_CACHE_DIR`` set by the user always wins.
"""

from __future__ import annotations

import navbot.kernels as _kernels
from navbot.kernels import (
    configure_cache,
    kernel_cache_dir,
    python_kernels,
    status,
    twins_supported,
    wait_warmup,
    warmup_done,
)

__all__ = [
    "warmup",
    "warmup_done",
    "wait_warmup",
    "status",
    "configure_cache",
    "kernel_cache_dir",
    "python_kernels",
    "twins_supported",
]


def warmup(background: bool = False, verbose: bool = False, stream=None) -> dict:
    """Compile or load every numba kernel navbot's learners use; once per process.

    ``background=True`` returns at once; the kernels are compiled in a child process
    (fills the disk cache) and then loaded by a daemon thread. Meanwhile kernel calls from
    any other thread run as plain Python (same results, slower). ``verbose`` prints
    ``compiling kernels (once) ...`` first when the cache is empty, and one line with the
    duration at the end, to ``stream`` (default stderr). Returns ``status()``.
    """
    from navbot.brain import NavBrain

    return _kernels.warmup(NavBrain, background, verbose, stream)
