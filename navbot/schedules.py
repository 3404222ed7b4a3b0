"""Engine-amplitude schedules for the non-stationary Mountain-Car variants (paper, section 4.2).

A schedule maps the index of a learning episode to an engine amplitude. The experiment
loop consults it at the start of every learning episode and sets ``world.amplitude``; the
worlds themselves know nothing of schedules. Time ``t`` is counted in learning episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Constant", "Reversal", "Drift", "Schedule", "schedule_from_dict"]


@dataclass(frozen=True)
class Constant:
    """The stationary problem: amplitude ``a0`` forever."""

    a0: float = 1.0

    def amplitude(self, episode: int) -> float:
        return self.a0

    def to_dict(self) -> dict:
        return {"kind": "constant", "a0": self.a0}


@dataclass(frozen=True)
class Reversal:
    """The engine is reversed (a -> -a) every ``every`` learning episodes."""

    every: int = 5000
    a0: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.every, int) or self.every < 1:
            raise ValueError(f"Reversal.every must be an integer >= 1, got {self.every!r}")

    def amplitude(self, episode: int) -> float:
        return self.a0 if (episode // self.every) % 2 == 0 else -self.a0

    def change_points(self, n_episodes: int) -> list[int]:
        """Episodes at which the engine flips, up to ``n_episodes``."""
        return list(range(self.every, n_episodes + 1, self.every))

    def to_dict(self) -> dict:
        return {"kind": "reversal", "every": self.every, "a0": self.a0}


@dataclass(frozen=True)
class Drift:
    """A slow drift ``A_t = a0 (1 + depth sin(2 pi t / period))``, t in learning episodes."""

    period: float = 6000.0
    a0: float = 1.0
    depth: float = 0.5

    def __post_init__(self) -> None:
        if not self.period > 0:
            raise ValueError(f"Drift.period must be > 0 episodes, got {self.period!r}")
        if not 0 <= self.depth < 1:
            raise ValueError(f"Drift.depth must lie in [0, 1), got {self.depth!r}")

    def amplitude(self, episode: int) -> float:
        return self.a0 * (1.0 + self.depth * math.sin(2.0 * math.pi * episode / self.period))

    def to_dict(self) -> dict:
        return {"kind": "drift", "period": self.period, "a0": self.a0, "depth": self.depth}


Schedule = Constant | Reversal | Drift

_KINDS = {"constant": Constant, "reversal": Reversal, "drift": Drift}


def schedule_from_dict(d: dict) -> Schedule:
    """Build a schedule from ``{"kind": ..., **params}``; unknown kinds or keys raise."""
    d = dict(d)
    kind = d.pop("kind", "constant")
    if kind not in _KINDS:
        raise ValueError(f"unknown schedule kind {kind!r}; expected one of {sorted(_KINDS)}")
    cls = _KINDS[kind]
    fields = set(cls.__dataclass_fields__)
    unknown = set(d) - fields
    if unknown:
        raise ValueError(
            f"unknown {kind} schedule key(s) {sorted(unknown)}; expected some of {sorted(fields)}"
        )
    return cls(**d)
