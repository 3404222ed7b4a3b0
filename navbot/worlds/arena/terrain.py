"""Terrain: what the ground does to a bot. Surfaces (grip, top speed), slopes, currents.

A layout may carry a ``terrain`` table (plain data, as a scenario file gives it)::

    "terrain": {
        "surface": "ground",                        # the default surface everywhere
        "patches": [{"name": "rink", "rect": [x0, y0, x1, y1], "surface": "ice"}],
        "hills": [{"name": "h1", "center": [x, y], "radius": r, "height": h}],
        "currents": [{"name": "belt", "rect": [x0, y0, x1, y1], "velocity": [vx, vy]}],
        "engine": 1.0,                              # the bots' engine strength factor
    }

- **Surfaces** scale the bot's grip (the force bound of its control joint, as a fraction
  of ``max_accel``) and its top speed. ``ice``: a fifth of the grip, 1.6x the top speed,
  so a bot overshoots corners and drifts. Later patches override earlier ones.
- **Hills** are cosine bumps ``h (1 + cos(pi d / r)) / 2`` (a negative height is a pit) of a
  height field; the ground pushes a bot downhill with ``g * grad h`` (``g = 9.81``). A hill
  whose steepest slope pushes harder than the bot's grip cannot be climbed from rest: it
  needs a run-up, a Mountain-Car in 2-D.
- **Currents** are conveyor zones: the ground there moves at ``velocity``, so a bot's
  friction drags it along (its command is relative to the moving ground).

- **Engine** scales every bot's acceleration and top speed (a weakened engine: 0.6).

All of it can change mid-run (``Arena.set_surface``, ``set_current``, ``set_engine``).
``Terrain`` evaluates the fields for many points at once (numpy, no pymunk).
"""

from __future__ import annotations

import copy
import math

import numpy as np

__all__ = ["GRAVITY", "SURFACES", "Terrain", "check_terrain"]

GRAVITY = 9.81
SURFACES = {
    "ground": {"grip": 1.0, "speed": 1.0},
    "ice": {"grip": 0.2, "speed": 1.6},
    "mud": {"grip": 0.5, "speed": 0.5},
}


def _nums(where: str, value, n: int) -> list[float]:
    try:
        vals = [float(v) for v in value]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where} must be {n} numbers, got {value!r}") from exc
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{where} must be {n} finite numbers, got {value!r}")
    return vals


def _surface(where: str, name) -> str:
    if name not in SURFACES:
        raise ValueError(f"{where} must be one of {sorted(SURFACES)}, got {name!r}")
    return name


def _rect(where: str, value, w: float, h: float) -> list[float]:
    x0, y0, x1, y1 = _nums(where, value, 4)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"{where} needs x1 > x0 and y1 > y0, got {value}")
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        raise ValueError(f"{where} {value} lies outside the {w} x {h} arena")
    return [x0, y0, x1, y1]


def check_terrain(terrain, size) -> dict:
    """Validate a layout's ``terrain`` table; return a normalized copy (all keys present)."""
    if not isinstance(terrain, dict):
        raise ValueError(f"layout terrain must be a table, got {terrain!r}")
    allowed = {"surface", "patches", "hills", "currents", "engine"}
    unknown = sorted(set(terrain) - allowed)
    if unknown:
        raise ValueError(f"layout terrain: unknown key(s) {unknown}; expected {sorted(allowed)}")
    w, h = size
    out = copy.deepcopy(terrain)
    out["surface"] = _surface("layout terrain surface", out.get("surface", "ground"))
    (eng,) = _nums("layout terrain engine", [out.get("engine", 1.0)], 1)
    if not 0 < eng <= 10:
        raise ValueError(f"layout terrain engine must be in (0, 10], got {eng}")
    out["engine"] = eng
    spec = {
        "patches": {"name", "rect", "surface"},
        "hills": {"name", "center", "radius", "height"},
        "currents": {"name", "rect", "velocity"},
    }
    for key, fields in spec.items():
        items = out.setdefault(key, [])
        if not isinstance(items, list):
            raise ValueError(f"layout terrain {key} must be a list of tables, got {items!r}")
        for i, item in enumerate(items):
            where = f"layout terrain {key}[{i}]"
            if not isinstance(item, dict):
                raise ValueError(f"{where} must be a table, got {item!r}")
            extra = sorted(set(item) - fields)
            if extra:
                raise ValueError(f"{where}: unknown key(s) {extra}; expected {sorted(fields)}")
            item.setdefault("name", f"{key}{i}")
            if key == "patches":
                item["rect"] = _rect(f"{where} rect", item.get("rect"), w, h)
                item["surface"] = _surface(f"{where} surface", item.get("surface"))
            elif key == "currents":
                item["rect"] = _rect(f"{where} rect", item.get("rect"), w, h)
                item["velocity"] = _nums(f"{where} velocity", item.get("velocity"), 2)
            else:
                item["center"] = _nums(f"{where} center", item.get("center"), 2)
                (r,) = _nums(f"{where} radius", [item.get("radius")], 1)
                (ht,) = _nums(f"{where} height", [item.get("height")], 1)
                if r <= 0:
                    raise ValueError(f"{where} radius must be > 0, got {r}")
                item["radius"], item["height"] = r, ht
    names = [it["name"] for k in spec for it in out[k]]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"layout terrain has two items named {dup[0]!r}")
    return out


class Terrain:
    """Vectorized terrain fields of one layout's ``terrain`` table (``None``: plain ground)."""

    def __init__(self, terrain: dict | None) -> None:
        self.spec = terrain or check_terrain({}, (1.0, 1.0))
        self.refresh()

    def refresh(self) -> None:
        """Re-read the table after an edit (a surface, a current or the engine changed)."""
        s = self.spec
        self.engine = float(s["engine"])
        self.flat = (
            s["surface"] == "ground"
            and not s["patches"]
            and not s["hills"]
            and not s["currents"]
            and self.engine == 1.0
        )
        self.has_hills = bool(s["hills"])

    def surface_at(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(grip fraction, top-speed factor) at points ``pos`` of shape (n, 2)."""
        base = SURFACES[self.spec["surface"]]
        grip = np.full(len(pos), base["grip"])
        speed = np.full(len(pos), base["speed"])
        for p in self.spec["patches"]:
            inside = _inside(pos, p["rect"])
            grip = np.where(inside, SURFACES[p["surface"]]["grip"], grip)
            speed = np.where(inside, SURFACES[p["surface"]]["speed"], speed)
        return grip, speed

    def braking(self, grip: np.ndarray, max_accel: float) -> np.ndarray:
        """The braking (m/s^2) a ``grip`` (from ``surface_at``) allows at the engine in force."""
        return max_accel * grip * self.engine

    def height(self, pos: np.ndarray) -> np.ndarray:
        """Height of the ground (m) at points ``pos``."""
        out = np.zeros(len(pos))
        for hl in self.spec["hills"]:
            d = np.hypot(pos[:, 0] - hl["center"][0], pos[:, 1] - hl["center"][1])
            bump = hl["height"] * (1.0 + np.cos(np.pi * np.minimum(d / hl["radius"], 1.0))) / 2
            out += bump
        return out

    def slope_accel(self, pos: np.ndarray) -> np.ndarray:
        """The ground's push ``-g grad h`` (m/s^2) at points ``pos``, shape (n, 2)."""
        out = np.zeros((len(pos), 2))
        for hl in self.spec["hills"]:
            dx = pos[:, 0] - hl["center"][0]
            dy = pos[:, 1] - hl["center"][1]
            d = np.hypot(dx, dy)
            r = hl["radius"]
            inside = (d < r) & (d > 1e-9)
            dhdd = -hl["height"] * np.pi / (2 * r) * np.sin(np.pi * np.minimum(d / r, 1.0))
            k = np.where(inside, -GRAVITY * dhdd / np.maximum(d, 1e-9), 0.0)
            out[:, 0] += k * dx
            out[:, 1] += k * dy
        return out

    def current_at(self, pos: np.ndarray) -> np.ndarray:
        """Ground velocity (m/s) of the conveyor zones at points ``pos``, shape (n, 2)."""
        out = np.zeros((len(pos), 2))
        for cz in self.spec["currents"]:
            inside = _inside(pos, cz["rect"])
            out[inside] = cz["velocity"]
        return out

    def item(self, key: str, name: str) -> dict:
        for it in self.spec[key]:
            if it["name"] == name:
                return it
        known = [it["name"] for it in self.spec[key]]
        raise ValueError(f"no terrain {key[:-1]} named {name!r}; known: {known}")


def _inside(pos: np.ndarray, rect) -> np.ndarray:
    x0, y0, x1, y1 = rect
    return (pos[:, 0] >= x0) & (pos[:, 0] <= x1) & (pos[:, 1] >= y0) & (pos[:, 1] <= y1)
