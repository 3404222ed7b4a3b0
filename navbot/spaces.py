"""Small space descriptions: a bounded box of reals, or a finite set of actions.

They play the role of Gymnasium's spaces without depending on Gymnasium. Learners,
worlds and the brain all describe what they accept with these two classes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Box", "Discrete", "Space", "check_array"]


def check_array(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 array, or raise a ValueError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Box:
    """A box ``low <= x <= high`` of real vectors with shape ``(dim,)``."""

    low: np.ndarray
    high: np.ndarray
    names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        low = np.atleast_1d(np.asarray(self.low, dtype=np.float64))
        high = np.atleast_1d(np.asarray(self.high, dtype=np.float64))
        if low.ndim != 1 or low.shape != high.shape:
            raise ValueError(
                f"Box low and high must be 1-D and of equal shape, got {low.shape} and {high.shape}"
            )
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(
                "Box bounds must be finite; supply explicit bounds for unbounded dimensions"
            )
        if np.any(high <= low):
            raise ValueError(f"Box needs high > low in every dimension, got {low} .. {high}")
        if self.names and len(self.names) != low.size:
            raise ValueError(f"Box has {low.size} dimensions but {len(self.names)} names")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def dim(self) -> int:
        return int(self.low.size)

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.dim,)

    @property
    def span(self) -> np.ndarray:
        return self.high - self.low

    def contains(self, x) -> bool:
        x = np.asarray(x, dtype=np.float64)
        return x.shape == self.shape and bool(np.all((x >= self.low) & (x <= self.high)))

    def check(self, name: str, x, clip: bool = False) -> np.ndarray:
        """Validate one point: right shape, finite, inside the box (or clipped into it)."""
        arr = check_array(name, x, self.shape)
        if clip:
            return np.clip(arr, self.low, self.high)
        if np.any(arr < self.low) or np.any(arr > self.high):
            raise ValueError(
                f"{name} {arr.tolist()} lies outside the box {self.low.tolist()} .. "
                f"{self.high.tolist()}"
            )
        return arr

    def check_batch(self, name: str, xs) -> np.ndarray:
        arr = check_array(name, xs)
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(f"{name} must have shape (n, {self.dim}), got {arr.shape}")
        return arr

    def to_dict(self) -> dict:
        return {
            "kind": "box",
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "names": list(self.names),
        }


@dataclass(frozen=True)
class Discrete:
    """The actions ``0 .. n-1``; ``values`` optionally gives each one a meaning (a force, say)."""

    n: int
    values: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        if not isinstance(self.n, int | np.integer) or isinstance(self.n, bool) or self.n < 1:
            raise ValueError(f"Discrete needs an integer n >= 1, got {self.n!r}")
        if self.values and len(self.values) != self.n:
            raise ValueError(f"Discrete({self.n}) got {len(self.values)} action values")
        object.__setattr__(self, "n", int(self.n))

    def contains(self, a) -> bool:
        return isinstance(a, int | np.integer) and 0 <= int(a) < self.n

    def check(self, name: str, a) -> int:
        if isinstance(a, bool) or not isinstance(a, int | np.integer):
            arr = np.asarray(a)
            if arr.shape == () and np.issubdtype(arr.dtype, np.integer):
                a = int(arr)
            else:
                raise ValueError(f"{name} must be an integer in [0, {self.n}), got {a!r}")
        if not 0 <= int(a) < self.n:
            raise ValueError(f"{name} must be an integer in [0, {self.n}), got {a!r}")
        return int(a)

    def to_dict(self) -> dict:
        return {"kind": "discrete", "n": self.n, "values": list(self.values)}


Space = Box | Discrete


def space_from_dict(d: dict) -> Space:
    kind = d.get("kind")
    if kind == "box":
        return Box(np.array(d["low"]), np.array(d["high"]), tuple(d.get("names", ())))
    if kind == "discrete":
        return Discrete(int(d["n"]), tuple(d.get("values", ())))
    raise ValueError(f"unknown space kind {kind!r}; expected 'box' or 'discrete'")
