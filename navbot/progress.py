"""A small progress line for long jobs, written to stderr (no dependency)."""

from __future__ import annotations

import math
import sys
import time

__all__ = ["Progress"]


class Progress:
    """``Progress(total, label, unit)``; ``update(done, **fields)``; ``close()`` ends the line.

    ``per``: ``done`` counts ``1/per`` of a unit (the harness counts runs in thousandths).
    On a terminal the line is redrawn in place; otherwise a line every 10 s, and only
    when something changed.
    """

    def __init__(
        self,
        total: int,
        label: str = "",
        stream=None,
        min_interval: float = 0.5,
        enabled: bool = True,
        unit: str = "steps",
        per: int = 1,
    ):
        self.total = max(int(total), 1)
        self.label = label
        self.unit = unit
        self.per = max(int(per), 1)
        self._printed = None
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
        frac = min(done / self.total, 1.0)
        key = (round(1000 * frac), tuple(fields.items()))
        if key == self._printed and not self._tty:
            return  # nothing new to say
        self._last, self._printed = now, key
        elapsed = now - self.t0
        if 0 < frac < 1:
            eta = f", {_duration(elapsed / frac - elapsed)} left"
        else:
            eta = ""
        bar = "#" * int(frac * 20)
        extra = "".join(f"  {k} {v}" for k, v in fields.items())
        line = (
            f"{self.label} [{bar:<20}] {math.floor(100 * frac):3d}%  {self._count(done)}/"
            f"{self._count(self.total)} {self.unit}  {_duration(elapsed)}{eta}{extra}"
        )
        self.stream.write(("\r" + line + "\033[K") if self._tty else (line + "\n"))
        self.stream.flush()

    def _count(self, n: int) -> str:
        if self.per == 1:
            return f"{int(n):,}"
        v = n / self.per
        if v == int(v):
            return f"{v:.0f}"
        return f"{math.floor(10 * v) / 10:.1f}"  # never shows 5.0/5 before the end

    def close(self, **fields) -> None:
        self.update(self.total, force=True, **fields)
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds // 60:.0f} min {seconds % 60:02.0f} s"
    return f"{seconds // 3600:.0f} h {seconds % 3600 // 60:02.0f} min"
