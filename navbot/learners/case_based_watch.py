"""The case-based learner's watches: a capped case base that keeps evicting, a kernel
that met a non-finite state."""

from __future__ import annotations

import warnings

import numpy as np

__all__ = ["CapWatch", "raise_nonfinite"]


class CapWatch:
    """A cap below the natural size: the Delta_s-cells that insertions touched estimate
    the cases an uncapped base would hold (about one per cell; 756 cases in 737 cells on
    Mountain-Car); warned after ``max_cases`` evictions, then 4x, 16x, ..."""

    def __init__(self, max_cases: int):
        self.cells: set = set()
        self.inserted = 0
        self.warn_at = max_cases  # after one full turnover

    def __call__(self, cb, s: np.ndarray) -> None:
        m = cb.meta[0]
        inserted = int(m["inserted"])
        if inserted == self.inserted:
            return
        self.inserted = inserted
        if len(self.cells) < 100 * cb.max_cases:
            z = (s - cb.low) * cb.factor
            self.cells.add(tuple(np.floor(z / cb.delta_s).astype(np.int64).tolist()))
        evicted = int(m["evicted"])
        if evicted >= self.warn_at:
            self.warn_at *= 4
            need = len(self.cells)
            warnings.warn(
                f"case base is full at max_cases={cb.max_cases} and evicting ({evicted} "
                f"evictions in {int(m['updates'])} updates); the states visited so far touch "
                f"{need} Delta_s-cells, and an uncapped base holds about one case per such "
                f"cell: raise max_cases to about {need}, or expect a worse policy",
                RuntimeWarning,
                stacklevel=3,
            )


def raise_nonfinite(code: int, s, s2):
    """The ValueError for a learning kernel's non-finite code (1: s, 2: s')."""
    if code == 1:
        raise ValueError(f"state must be finite, got {s.tolist()}")
    raise ValueError(f"next_state must be finite, got {s2.tolist()}")
