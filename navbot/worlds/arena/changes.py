"""Changes mid-run: doors open and close, obstacles move, appear and vanish.

Each change edits the arena's layout copy and its static shapes, then rebuilds the
planning grid and the distance fields; goals that became unreachable move (``truncated``
at the next step). ``Arena`` mixes these methods in.
"""

from __future__ import annotations

import math

import numpy as np

from navbot.spaces import check_array

__all__ = ["LayoutChanges"]


class LayoutChanges:
    """Mid-run layout edits for ``Arena`` (uses its layout, static shapes and grid)."""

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
