"""A busy-polling event loop for ``navbot serve``: stay awake briefly between requests.

On an idle machine, a one-bot game and the server hand the CPU back and forth: the game
sends, blocks, the server wakes, replies, blocks. The scheduler wakes each of them on
whichever CPU is idle, and an idle (virtual) CPU first has to come out of its halt, with
cold caches: the measured round trip and both sides' CPU time per message rise about 3x
(docs/notes/issue-15.md). A loaded machine hides this, because no CPU is idle.

``BusyPollSelector`` polls without blocking for up to ``spin`` seconds after the last
event before it blocks, yielding the CPU on every empty poll (``os.sched_yield``), so a
request that arrives within the window finds the server running. The cost is bounded:
at most ``spin`` seconds of polling per burst of requests; an idle server blocks as usual.
"""

from __future__ import annotations

import asyncio
import os
import selectors
import time

__all__ = ["BusyPollSelector", "new_event_loop"]

_yield = getattr(os, "sched_yield", lambda: None)


class BusyPollSelector(selectors.DefaultSelector):
    """The platform's default selector, polling up to ``spin`` s after an event first."""

    def __init__(self, spin: float):
        super().__init__()
        self.spin = float(spin)
        self._last = 0.0  # monotonic time of the last poll that found an event

    def select(self, timeout: float | None = None):
        if timeout is None or timeout > 0:
            now = time.monotonic()
            end = self._last + self.spin
            if timeout is not None:
                end = min(end, now + timeout)
            while now < end:
                ready = super().select(0)
                if ready:
                    self._last = now
                    return ready
                _yield()
                now = time.monotonic()
        ready = super().select(timeout)
        if ready:
            self._last = time.monotonic()
        return ready


def new_event_loop(spin: float) -> asyncio.AbstractEventLoop:
    """A new event loop that busy-polls ``spin`` seconds (0: the standard loop)."""
    if spin > 0:
        return asyncio.SelectorEventLoop(BusyPollSelector(spin))
    return asyncio.new_event_loop()
