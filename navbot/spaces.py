"""Small space descriptions: a bounded box of reals, or a finite set of actions.

They play the role of Gymnasium's spaces without depending on Gymnasium. Learners,
worlds and the brain all describe what they accept with these two classes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Box", "Discrete", "Space", "check_array", "real_array", "MAX_DIM", "MAX_ACTIONS"]

#: at most this many dimensions in a Box (learners allocate per dimension)
MAX_DIM = 1024
#: at most this many Discrete actions (learners allocate per action, some per action pair)
MAX_ACTIONS = 65536
_REAL_KINDS = ("i", "u", "f")


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 200 else text[:200] + "..."


def _not_real(name: str, value) -> str:
    return f"{name} must be numeric (real numbers, no bools or strings), got {_short(value)}"


def real_array(name: str, value) -> np.ndarray:
    """``value`` as a float64 array of real numbers: bools, strings, complex and other
    objects are refused (numpy would turn ``"1"`` or ``True`` into 1.0), as are integers
    too large for a float. Not checked for finiteness; see ``check_array``."""
    if isinstance(value, np.ndarray):
        arr = value
    elif isinstance(value, str | bytes | bool | np.bool_):
        raise ValueError(_not_real(name, value))
    else:
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{name} must be numeric, got {_short(value)}") from exc
        if arr.dtype.kind in _REAL_KINDS + ("O",) and isinstance(value, list | tuple):
            # numpy turns [True, 2.0] into floats: look at the elements themselves
            try:
                flat = np.asarray(value, dtype=object).reshape(-1)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name} must be numeric, got {_short(value)}") from exc
            for x in flat:
                if isinstance(x, bool | np.bool_) or not isinstance(
                    x, int | float | np.integer | np.floating
                ):
                    raise ValueError(_not_real(name, value))
            if arr.dtype.kind == "O":
                try:
                    arr = np.array([float(x) for x in flat]).reshape(arr.shape)
                except OverflowError as exc:
                    raise ValueError(f"{name} is too large for a float: {_short(value)}") from exc
    if arr.dtype.kind not in _REAL_KINDS:
        raise ValueError(_not_real(name, value))
    return arr if arr.dtype == np.float64 else arr.astype(np.float64)


def check_array(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 array, or raise a ValueError naming ``name``."""
    arr = real_array(name, value)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf), got {_short(arr.tolist())}")
    return arr


@dataclass(frozen=True)
class Box:
    """A box ``low <= x <= high`` of real vectors with shape ``(dim,)``."""

    low: np.ndarray
    high: np.ndarray
    names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        low = np.atleast_1d(real_array("Box low", self.low))
        high = np.atleast_1d(real_array("Box high", self.high))
        if low.ndim != 1 or low.shape != high.shape:
            raise ValueError(
                f"Box low and high must be 1-D and of equal shape, got {low.shape} and {high.shape}"
            )
        if not 1 <= low.size <= MAX_DIM:
            raise ValueError(f"Box needs 1 to {MAX_DIM} dimensions, got {low.size}")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(
                "Box bounds must be finite; supply explicit bounds for unbounded dimensions"
            )
        if np.any(high <= low):
            raise ValueError(f"Box needs high > low in every dimension, got {low} .. {high}")
        if self.names and len(self.names) != low.size:
            raise ValueError(f"Box has {low.size} dimensions but {len(self.names)} names")
        if not all(isinstance(n, str) for n in self.names):
            raise ValueError(f"Box names must be strings, got {_short(self.names)}")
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
            raise ValueError(f"Discrete needs an integer n >= 1, got {_short(self.n)}")
        if self.n > MAX_ACTIONS:
            raise ValueError(f"Discrete needs n <= {MAX_ACTIONS} actions, got {self.n}")
        if self.values and len(self.values) != self.n:
            raise ValueError(f"Discrete({self.n}) got {len(self.values)} action values")
        values = tuple(check_array("Discrete values", list(self.values)).tolist())
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "values", values)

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
    """The space ``to_dict`` described; unknown keys and wrong types raise ValueError."""
    if not isinstance(d, dict):
        raise ValueError(f"a space must be a dict, got {_short(d)}")
    kind = d.get("kind")
    keys = {"box": {"kind", "low", "high", "names"}, "discrete": {"kind", "n", "values"}}
    if kind not in keys:
        raise ValueError(f"unknown space kind {_short(kind)}; expected 'box' or 'discrete'")
    unknown = sorted(set(d) - keys[kind], key=str)
    if unknown:
        raise ValueError(f"{kind} space: unknown key(s) {_short(unknown)}")
    seqs = {k: d.get(k, []) for k in ("low", "high", "names", "values")}
    for k, v in seqs.items():
        if not isinstance(v, list | tuple):
            raise ValueError(f"{kind} space {k!r} must be a list, got {_short(v)}")
    if kind == "box":
        return Box(
            real_array("low", seqs["low"]), real_array("high", seqs["high"]), tuple(seqs["names"])
        )
    n = d.get("n")
    if isinstance(n, bool) or not isinstance(n, int):
        raise ValueError(f"discrete space n must be an integer, got {_short(n)}")
    return Discrete(n, tuple(seqs["values"]))
