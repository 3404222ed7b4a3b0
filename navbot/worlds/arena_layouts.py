"""Arena layouts as plain data: walls (boxes), pillars (circles), doors and terrain, in metres.

A layout is a dict, as a scenario file would give it::

    {"name": "rooms", "size": [16, 12],
     "boxes":   [{"name": "w1", "rect": [x0, y0, x1, y1]}, ...],
     "circles": [{"name": "p1", "center": [x, y], "radius": r}, ...],
     "doors":   [{"name": "d1", "rect": [x0, y0, x1, y1], "open": true}, ...],
     "terrain": {...}}   # optional: surfaces, hills, currents (see arena.terrain)

Named layouts: ``open``, ``pillars``, ``rooms`` (four rooms, four doors), ``ice`` (pillars on
ice), ``slopes`` (four hills and a pit, four pillars), ``currents`` (pillars, two conveyor
belts), ``rink`` (pillars, the middle 10 x 9 m on ice).

The arena's outer boundary is always a wall. A closed door is a wall box; an open one is
nothing. A box or circle with ``"hidden": true`` is absent until toggled (an obstacle that
appears mid-run). ``check_layout`` validates one and returns a normalized copy;
``clearance`` gives the distance from points to the nearest obstacle, which the world uses
for spawn checks and the planning grid.
"""

from __future__ import annotations

import copy
import math

import numpy as np

__all__ = ["LAYOUTS", "check_layout", "clearance", "get_layout"]

W, H = 16.0, 12.0


def _pillars() -> dict:
    circles = []
    k = 0
    for j, y in enumerate((2.5, 6.0, 9.5)):
        xs = (3.0, 6.5, 10.0, 13.5) if j % 2 == 0 else (4.75, 8.25, 11.75)
        for x in xs:
            k += 1
            circles.append({"name": f"p{k}", "center": [x, y], "radius": 0.6})
    return {"name": "pillars", "size": [W, H], "boxes": [], "circles": circles, "doors": []}


def _rooms() -> dict:
    # Four rooms of 8 x 6 m; each interior wall half carries one door 1.6 m wide.
    t = 0.1  # half wall thickness
    door = 0.8  # half door width
    boxes = [
        # vertical wall x = 8, doors centred at y = 3 and y = 9
        {"name": "v_low", "rect": [8 - t, 0.0, 8 + t, 3 - door]},
        {"name": "v_mid", "rect": [8 - t, 3 + door, 8 + t, 9 - door]},
        {"name": "v_high", "rect": [8 - t, 9 + door, 8 + t, 12.0]},
        # horizontal wall y = 6, doors centred at x = 4 and x = 12
        {"name": "h_left", "rect": [0.0, 6 - t, 4 - door, 6 + t]},
        {"name": "h_mid_l", "rect": [4 + door, 6 - t, 8 - t, 6 + t]},
        {"name": "h_mid_r", "rect": [8 + t, 6 - t, 12 - door, 6 + t]},
        {"name": "h_right", "rect": [12 + door, 6 - t, 16.0, 6 + t]},
    ]
    doors = [
        {"name": "door_south", "rect": [8 - t, 3 - door, 8 + t, 3 + door], "open": True},
        {"name": "door_north", "rect": [8 - t, 9 - door, 8 + t, 9 + door], "open": True},
        {"name": "door_west", "rect": [4 - door, 6 - t, 4 + door, 6 + t], "open": True},
        {"name": "door_east", "rect": [12 - door, 6 - t, 12 + door, 6 + t], "open": True},
    ]
    return {"name": "rooms", "size": [W, H], "boxes": boxes, "circles": [], "doors": doors}


def _ice() -> dict:
    return {**_pillars(), "name": "ice", "terrain": {"surface": "ice"}}


def _slopes() -> dict:
    # Cosine hills and a pit between four pillars. The ground pushes with up to 18.5 m/s^2
    # on the steep ones (more than the bot's 12 m/s^2 grip): those are climbed only at full
    # speed in a straight line, and a bot that turns on their flank slides back down.
    steep = [([4.5, 3.5], 2.4), ([11.5, 8.5], 2.4), ([8.0, 6.0], -2.4)]
    gentle = [([11.5, 3.5], 1.5), ([4.5, 8.5], 1.5)]
    hills = [
        {"name": f"hill{k}", "center": c, "radius": 2.0, "height": h}
        for k, (c, h) in enumerate(steep + gentle)
    ]
    circles = [
        {"name": f"p{k}", "center": c, "radius": 0.6}
        for k, c in enumerate(([8.0, 2.0], [8.0, 10.0], [1.8, 6.0], [14.2, 6.0]), start=1)
    ]
    terrain = {"surface": "ground", "hills": hills}
    return {"name": "slopes", "size": [W, H], "boxes": [], "circles": circles, "doors": [],
            "terrain": terrain}  # fmt: skip


def _currents() -> dict:
    belts = [
        {"name": "belt_west", "rect": [3.0, 0.0, 5.0, 12.0], "velocity": [0.0, 1.5]},
        {"name": "belt_east", "rect": [11.0, 0.0, 13.0, 12.0], "velocity": [0.0, -1.5]},
    ]
    return {**_pillars(), "name": "currents", "terrain": {"currents": belts}}


def _rink() -> dict:
    rink = [{"name": "rink", "rect": [3.0, 1.5, 13.0, 10.5], "surface": "ice"}]
    return {**_pillars(), "name": "rink", "terrain": {"patches": rink}}


LAYOUTS = {
    "open": lambda: {"name": "open", "size": [W, H], "boxes": [], "circles": [], "doors": []},
    "pillars": _pillars,
    "rooms": _rooms,
    "ice": _ice,
    "slopes": _slopes,
    "currents": _currents,
    "rink": _rink,
}


def get_layout(layout) -> dict:
    """A validated layout from a name in ``LAYOUTS`` or a layout dict."""
    if isinstance(layout, str):
        if layout not in LAYOUTS:
            raise ValueError(f"unknown arena layout {layout!r}; expected one of {sorted(LAYOUTS)}")
        return check_layout(LAYOUTS[layout]())
    if isinstance(layout, dict):
        return check_layout(layout)
    raise ValueError(f"arena layout must be a name or a dict, got {type(layout).__name__}")


def _numbers(where: str, value, n: int) -> list[float]:
    try:
        vals = [float(v) for v in value]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where} must be {n} numbers, got {value!r}") from exc
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{where} must be {n} finite numbers, got {value!r}")
    return vals


def check_layout(layout: dict) -> dict:
    """Validate a layout dict (unknown keys, shapes outside the arena, duplicate names)."""
    allowed = {"name", "size", "boxes", "circles", "doors", "terrain"}
    unknown = sorted(set(layout) - allowed)
    if unknown:
        raise ValueError(
            f"arena layout: unknown key(s) {unknown}; expected some of {sorted(allowed)}"
        )
    out = copy.deepcopy(layout)
    out.setdefault("name", "custom")
    w, h = _numbers("layout size", out.get("size", [W, H]), 2)
    if w <= 1 or h <= 1:
        raise ValueError(f"layout size must exceed 1 x 1 m, got {w} x {h}")
    out["size"] = [w, h]
    if "terrain" in out:
        from navbot.worlds.arena.terrain import check_terrain

        out["terrain"] = check_terrain(out["terrain"], (w, h))
    names: set[str] = set()
    _check_rects(out, w, h)
    _check_circles(out, w, h)
    for key in ("boxes", "circles", "doors"):
        for item in out[key]:
            if item["name"] in names:
                raise ValueError(f"layout has two shapes named {item['name']!r}")
            names.add(item["name"])
    return out


def _check_rects(out: dict, w: float, h: float) -> None:
    """Boxes and doors: known keys, a name, a rect inside the arena (normalized in place)."""
    for key, fields in (("boxes", {"name", "rect", "hidden"}), ("doors", {"name", "rect", "open"})):
        items = out.setdefault(key, [])
        for i, item in enumerate(items):
            where = f"layout {key}[{i}]"
            extra = sorted(set(item) - fields)
            if extra:
                raise ValueError(f"{where}: unknown key(s) {extra}; expected {sorted(fields)}")
            item.setdefault("name", f"{key}{i}")
            x0, y0, x1, y1 = _numbers(f"{where} rect", item.get("rect"), 4)
            if not (x1 > x0 and y1 > y0):
                raise ValueError(f"{where} rect needs x1 > x0 and y1 > y0, got {item['rect']}")
            if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
                raise ValueError(f"{where} rect {item['rect']} lies outside the {w} x {h} arena")
            item["rect"] = [x0, y0, x1, y1]
            if key == "doors":
                item["open"] = bool(item.get("open", True))
            else:
                item["hidden"] = bool(item.get("hidden", False))


def _check_circles(out: dict, w: float, h: float) -> None:
    """Circles: known keys, a name, a centre and radius inside the arena (in place)."""
    for i, item in enumerate(out.setdefault("circles", [])):
        where = f"layout circles[{i}]"
        extra = sorted(set(item) - {"name", "center", "radius", "hidden"})
        if extra:
            raise ValueError(f"{where}: unknown key(s) {extra}; expected center, name, radius")
        item["hidden"] = bool(item.get("hidden", False))
        item.setdefault("name", f"circle{i}")
        cx, cy = _numbers(f"{where} center", item.get("center"), 2)
        (r,) = _numbers(f"{where} radius", [item.get("radius")], 1)
        if r <= 0:
            raise ValueError(f"{where} radius must be > 0, got {r}")
        if cx - r < 0 or cy - r < 0 or cx + r > w or cy + r > h:
            raise ValueError(f"{where} at {[cx, cy]} r={r} lies outside the {w} x {h} arena")
        item["center"], item["radius"] = [cx, cy], r


def clearance(layout: dict, points) -> np.ndarray:
    """Distance from each point (shape (n, 2)) to the nearest wall, pillar, closed door or edge.

    Negative inside a pillar; zero inside a box.
    """
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    x, y = p[:, 0], p[:, 1]
    w, h = layout["size"]
    d = np.minimum(np.minimum(x, w - x), np.minimum(y, h - y))
    rects = [b["rect"] for b in layout["boxes"] if not b.get("hidden")]
    rects += [dr["rect"] for dr in layout["doors"] if not dr["open"]]
    for x0, y0, x1, y1 in rects:
        dx = np.maximum(np.maximum(x0 - x, 0.0), x - x1)
        dy = np.maximum(np.maximum(y0 - y, 0.0), y - y1)
        d = np.minimum(d, np.hypot(dx, dy))
    for c in layout["circles"]:
        if c.get("hidden"):
            continue
        d = np.minimum(d, np.hypot(x - c["center"][0], y - c["center"][1]) - c["radius"])
    return d
