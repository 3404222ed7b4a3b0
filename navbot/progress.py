"""A small progress line for long jobs, written to stderr (no dependency)."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """``Progress(total, label)``; call ``update(done, **fields)``; ``close()`` ends the line."""

    def __init__(
        self,
        total: int,
        label: str = "",
        stream=None,
        min_interval: float = 0.5,
        enabled: bool = True,
    ):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.min_interval = min_interval
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, done: int, force: bool = False, **fields) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < (self.min_interval if self._tty else 10.0):
            return
        self._last = now
        frac = min(done / self.total, 1.0)
        elapsed = now - self.t0
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        bar = "#" * int(frac * 20)
        extra = " ".join(f"{k}={v}" for k, v in fields.items())
        line = (
            f"{self.label} [{bar:<20}] {100 * frac:5.1f}% {done}/{self.total} "
            f"{elapsed:6.1f}s eta {eta:6.1f}s {extra}"
        )
        self.stream.write(("\r" + line) if self._tty else (line + "\n"))
        self.stream.flush()

    def close(self, **fields) -> None:
        self.update(self.total, force=True, **fields)
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()
