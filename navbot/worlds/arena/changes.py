"""Changes mid-run: doors open and close, obstacles move, appear and vanish; the ground
turns to ice, an engine weakens, a current reverses.

Each layout change edits the arena's layout copy and its static shapes, then rebuilds the
planning grid and the distance fields; goals that became unreachable move (``truncated``
at the next step). Terrain changes edit the layout's ``terrain`` table, which a fresh
arena built from ``world.layout`` (an evaluation) inherits. ``Arena`` mixes these in.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from navbot.spaces import check_array
from navbot.worlds.arena.bodies import CAT_WALL, WALL_TYPE

__all__ = ["LayoutChanges"]


class LayoutChanges:
    """Mid-run layout edits for ``Arena`` (uses its layout, static shapes and grid)."""

    def _box_shape(self, rect) -> pymunk.Poly:
        x0, y0, x1, y1 = rect
        verts = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        return pymunk.Poly(self.space.static_body, verts)

    def _circle_shape(self, item) -> pymunk.Circle:
        return pymunk.Circle(self.space.static_body, item["radius"], tuple(item["center"]))

    def _add_static(self, name: str, shapes: list) -> None:
        for s in self._static.pop(name, []):
            self.space.remove(s)
        for s in shapes:
            s.collision_type = WALL_TYPE
            s.filter = pymunk.ShapeFilter(categories=CAT_WALL)
            s.friction = 0.0
            s.elasticity = 0.0
            self.space.add(s)
        self._static[name] = shapes

    def set_door(self, name: str, open_: bool) -> None:
        """Open or close the door ``name``; the planning grid follows."""
        door = self._item("doors", name)
        door["open"] = bool(open_)
        self._add_static(name, [] if door["open"] else [self._box_shape(door["rect"])])
        self._after_change({"kind": "door", "name": name, "open": door["open"]})

    def move_obstacle(self, name: str, center) -> None:
        """Move pillar ``name`` (a circle) or box ``name`` so that its centre is ``center``."""
        p = check_array("obstacle centre", center, (2,))
        for key in ("circles", "boxes"):
            for item in self.layout[key]:
                if item["name"] != name:
                    continue
                if key == "circles":
                    r = item["radius"]
                    if not (r <= p[0] <= self.width - r and r <= p[1] <= self.height - r):
                        raise ValueError(f"pillar {name!r} at {p.tolist()} leaves the arena")
                    item["center"] = p.tolist()
                    shapes = [self._circle_shape(item)]
                else:
                    x0, y0, x1, y1 = item["rect"]
                    hw, hh = (x1 - x0) / 2, (y1 - y0) / 2
                    if not (hw <= p[0] <= self.width - hw and hh <= p[1] <= self.height - hh):
                        raise ValueError(f"box {name!r} at {p.tolist()} leaves the arena")
                    item["rect"] = [p[0] - hw, p[1] - hh, p[0] + hw, p[1] + hh]
                    shapes = [self._box_shape(item["rect"])]
                self._add_static(name, shapes)
                self._after_change({"kind": "move", "name": name, "center": p.tolist()})
                return
        raise ValueError(f"no obstacle named {name!r}; known: {self._names('circles', 'boxes')}")

    def toggle(self, name: str) -> None:
        """Demos' key: flip a door, or remove/restore any other obstacle."""
        if any(d["name"] == name for d in self.layout["doors"]):
            self.set_door(name, not self._item("doors", name)["open"])
            return
        for key in ("circles", "boxes"):
            for item in self.layout[key]:
                if item["name"] == name:
                    hidden = item.get("hidden", False)
                    item["hidden"] = not hidden
                    if item["hidden"]:
                        self._add_static(name, [])
                    elif key == "circles":
                        self._add_static(name, [self._circle_shape(item)])
                    else:
                        self._add_static(name, [self._box_shape(item["rect"])])
                    self._after_change({"kind": "toggle", "name": name})
                    return
        raise ValueError(f"no obstacle or door named {name!r}")

    def _item(self, key: str, name: str) -> dict:
        for item in self.layout[key]:
            if item["name"] == name:
                return item
        raise ValueError(f"no {key[:-1]} named {name!r}; known: {self._names(key)}")

    def _names(self, *keys) -> list[str]:
        return [it["name"] for k in keys for it in self.layout[k]]

    def _after_change(self, event: dict) -> None:
        self._rebuild_grid()
        self.changes.append({**event, "time": self.time})
        self._pending_truncate = set()
        for i, b in enumerate(self.bots):
            if b.idle or not math.isfinite(b.timeout):
                continue
            cell = self.grid.cell_of(b.goal)
            start = self._free_cell_near(np.array(b.body.position))
            if self.grid.blocked[cell] or self._labels[cell] != self._labels[start]:
                self._pending_truncate.add(i)
            else:
                b.dist = self._distance(b.goal, np.array(b.body.position))

    # -- terrain changes -------------------------------------------------------------------
    def _terrain_edit(self) -> dict:
        self.layout["terrain"] = self.terrain.spec
        return self.terrain.spec

    def set_surface(self, surface: str, patch: str | None = None) -> None:
        """Turn the whole ground (or terrain patch ``patch``) into ``surface`` (e.g. ice)."""
        from navbot.worlds.arena.terrain import SURFACES

        if surface not in SURFACES:
            raise ValueError(f"surface must be one of {sorted(SURFACES)}, got {surface!r}")
        spec = self._terrain_edit()
        if patch is None:
            spec["surface"] = surface
            for p in spec["patches"]:
                p["surface"] = surface
        else:
            self.terrain.item("patches", patch)["surface"] = surface
        self.terrain.refresh()
        self.changes.append(
            {"kind": "surface", "surface": surface, "name": patch, "time": self.time}
        )

    def set_engine(self, factor: float) -> None:
        """Scale every bot's engine (acceleration and top speed) to ``factor`` of nominal."""
        if isinstance(factor, bool) or not isinstance(factor, int | float):
            raise ValueError(f"engine factor must be a number in (0, 10], got {factor!r}")
        if not 0 < factor <= 10:
            raise ValueError(f"engine factor must be in (0, 10], got {factor}")
        self._terrain_edit()["engine"] = float(factor)
        self.terrain.refresh()
        self.changes.append({"kind": "engine", "factor": float(factor), "time": self.time})

    def set_current(self, name: str, velocity=None) -> None:
        """Set current ``name``'s ground velocity (m/s); ``None`` reverses it."""
        self._terrain_edit()
        item = self.terrain.item("currents", name)
        if velocity is None:
            v = [-item["velocity"][0], -item["velocity"][1]]
        else:
            v = check_array("current velocity", velocity, (2,)).tolist()
        item["velocity"] = [float(v[0]), float(v[1])]
        self.terrain.refresh()
        self.changes.append({"kind": "current", "name": name, "velocity": v, "time": self.time})
