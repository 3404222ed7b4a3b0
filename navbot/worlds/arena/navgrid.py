"""The arena's navigation grid: inflated occupancy, connected regions and geodesic distances.

``NavGrid`` rebuilds the planning grid from a layout (cells whose centre lies closer than
the bot radius + ``plan_margin`` to an obstacle are blocked; with ``steep_cost`` the cells
whose ground push exceeds the grip cost more to cross, and no taut route cuts across them),
labels its connected regions and caches one distance field per goal cell (scipy's C
Dijkstra through ``FieldSolver``).
Each field also stores, per cell, the cell ``hint_lookahead`` steps down its gradient: the
route-hint waypoint. ``geodesic`` interpolates a field bilinearly; ``shortest_path``
descends it and string-pulls the cells; ``lower_bound`` turns that length into seconds.
"""

from __future__ import annotations

import math

import numpy as np

from navbot.planning.astar import FieldSolver, Grid, line_of_sight, path_length, smooth_path
from navbot.worlds.arena_layouts import clearance

__all__ = ["NavGrid", "components", "steep_cost"]

NEIGH = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


class NavGrid:
    """Planning grid, regions and cached distance fields for one arena layout."""

    def __init__(self, width: float, height: float, config) -> None:
        self.width, self.height = width, height
        self.config = config
        # per goal cell: (distance field, hint waypoints, the distances as a flat list of
        # floats, which per-bot Python lookups read ~10x faster than numpy scalars)
        self.fields: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, list]] = {}
        self._by_goal: dict[tuple[float, float], tuple[np.ndarray, np.ndarray, list]] = {}
        self._steps: dict[tuple[int, int], np.ndarray] = {}  # per goal cell: one descent step
        self._sight: dict[tuple[tuple[int, int], int], int] = {}  # (goal cell, cell): waypoint

    def rebuild(self, layout: dict) -> None:
        """Recompute the grid, its regions and drop every cached field."""
        c = self.config
        res = c.grid_res
        cols, rows = int(round(self.width / res)), int(round(self.height / res))
        xs = (np.arange(cols) + 0.5) * res
        ys = (np.arange(rows) + 0.5) * res
        X, Y = np.meshgrid(xs, ys)
        pts = np.stack([X.ravel(), Y.ravel()], axis=1)
        cl = clearance(layout, pts).reshape(rows, cols)
        cost = steep_cost(layout, pts, c).reshape(rows, cols) if c.steep_cost > 0 else None
        self.grid = Grid.from_clearance(cl, c.bot_radius + c.plan_margin, res, cost=cost)
        self.solver = FieldSolver(self.grid)
        self.labels = components(self.grid.blocked)
        self.fields.clear()
        self._by_goal.clear()
        self._steps.clear()
        self._sight.clear()

    def free_cell_near(self, xy) -> tuple[int, int]:
        """The cell of ``xy``, or the nearest free one when it is pressed against a wall."""
        r, c = self.grid.cell_of(xy)
        if not self.grid.blocked[r, c]:
            return r, c
        rows, cols = self.grid.shape
        for rad in range(1, 6):
            best = None
            for dr in range(-rad, rad + 1):
                for dc in range(-rad, rad + 1):
                    rr, cc = r + dr, c + dc
                    if 0 <= rr < rows and 0 <= cc < cols and not self.grid.blocked[rr, cc]:
                        d = dr * dr + dc * dc
                        if best is None or d < best[0]:
                            best = (d, (rr, cc))
            if best is not None:
                return best[1]
        return r, c

    def field(self, goal_xy) -> tuple[np.ndarray, np.ndarray]:
        """(distance in m, hint waypoint flat index) for the goal's cell, cached."""
        return self._entry(goal_xy)[:2]

    def _entry(self, goal_xy) -> tuple[np.ndarray, np.ndarray, list]:
        key = (float(goal_xy[0]), float(goal_xy[1]))
        hit = self._by_goal.get(key)
        if hit is not None:  # the same goal point as last time: skip the cell lookup
            return hit
        cell = self.grid.cell_of(goal_xy)
        hit = self.fields.get(cell)
        if hit is not None:
            if len(self._by_goal) > 4096:
                self._by_goal.clear()
            self._by_goal[key] = hit
            return hit
        dist = self.solver.field(cell) * self.grid.res
        rows, cols = dist.shape
        pad = np.pad(dist, 1, constant_values=np.inf)
        flat = np.arange(rows * cols).reshape(rows, cols)
        best = dist.copy()
        parent = flat.copy()
        for dr, dc in NEIGH:
            nb = pad[1 + dr : 1 + dr + rows, 1 + dc : 1 + dc + cols]
            better = nb < best - 1e-12
            best = np.where(better, nb, best)
            idx = np.clip(flat + dr * cols + dc, 0, rows * cols - 1)
            parent = np.where(better, idx, parent)
        step = parent.ravel()
        hint = step.copy()
        for _ in range(self.config.hint_lookahead - 1):
            hint = step[hint]
        if len(self.fields) > 4096:
            self.fields.clear()
            self._by_goal.clear()
            self._steps.clear()
            self._sight.clear()
        self._steps[cell] = step
        hit = (dist, hint, dist.ravel().tolist())
        self.fields[cell] = self._by_goal[key] = hit
        return hit

    def hint_point(self, goal, pos) -> np.ndarray:
        """The route-hint waypoint for a bot at ``pos``: ``hint_lookahead`` cells ahead."""
        if self.grid.blocked[self.grid.cell_of(goal)]:
            return goal  # a change just covered the goal; it moves on the next step
        dist, hint = self.field(goal)
        cell = self.free_cell_near(pos)
        if not math.isfinite(dist[cell]):
            return goal
        rows, cols = dist.shape
        g = self.grid.cell_of(goal)
        if self.config.hint_sight > 0:
            w = self._sight_waypoint(g, cell, int(hint[cell[0] * cols + cell[1]]))
            if w < 0:
                return goal
        else:
            w = int(hint[cell[0] * cols + cell[1]])
        wr, wc = divmod(w, cols)
        if (wr, wc) == g:
            return goal
        return self.grid.centre((wr, wc))

    def _sight_waypoint(self, goal_cell, cell, near: int) -> int:
        """The farthest cell down the route from ``cell`` (within ``hint_sight`` m) that its
        centre sees, or ``near`` (the lookahead waypoint) when none farther does; -1: the
        goal itself is in sight. Cached per (goal cell, cell)."""
        rows, cols = self.grid.shape
        here = cell[0] * cols + cell[1]
        key = (goal_cell, here)
        hit = self._sight.get(key)
        if hit is not None:
            return hit
        step = self._steps[goal_cell]
        g = goal_cell[0] * cols + goal_cell[1]
        route, w = [], here
        for _ in range(max(int(self.config.hint_sight / self.grid.res), 1)):
            if w == g:
                break
            w = int(step[w])
            route.append(w)
        out = near
        at = self.grid.centre(cell)
        near_k = route.index(near) if near in route else -1
        for k in range(len(route) - 1, near_k, -1):
            if line_of_sight(self.grid, at, self.grid.centre(divmod(route[k], cols))):
                out = route[k]
                break
        if out == g:
            out = -1
        if len(self._sight) > 200_000:
            self._sight.clear()
        self._sight[key] = out
        return out

    def far_point(self, goal, pos, hops: int = 3) -> np.ndarray:
        """The route point ``hops`` hint waypoints ahead (3: about 3 m), or the goal."""
        if self.grid.blocked[self.grid.cell_of(goal)]:
            return goal
        dist, hint = self.field(goal)
        cell = self.free_cell_near(pos)
        if not math.isfinite(dist[cell]):
            return goal
        rows, cols = dist.shape
        w = cell[0] * cols + cell[1]
        g = self.grid.cell_of(goal)
        for _ in range(hops):
            w = int(hint[w])
            if divmod(w, cols) == g:
                return goal
        return self.grid.centre(divmod(w, cols))

    def geodesic(self, goal_xy, xy) -> float:
        """Distance field value at ``xy`` for a goal at ``goal_xy``, bilinear between cells."""
        dist, _, d = self._entry(goal_xy)
        res = self.grid.res
        u = float(xy[0]) / res - 0.5
        v = float(xy[1]) / res - 0.5
        c0, r0 = int(math.floor(u)), int(math.floor(v))
        fu, fv = u - c0, v - r0
        rows, cols = dist.shape
        tot = wsum = 0.0
        for dr, dc, w in (
            (0, 0, (1 - fu) * (1 - fv)),
            (0, 1, fu * (1 - fv)),
            (1, 0, (1 - fu) * fv),
            (1, 1, fu * fv),
        ):
            r, c = r0 + dr, c0 + dc
            if 0 <= r < rows and 0 <= c < cols and w > 0:
                x = d[r * cols + c]
                if x != math.inf:  # distances are >= 0 or inf, never nan
                    tot, wsum = tot + w * x, wsum + w
        if wsum <= 1e-9:
            cell = self.free_cell_near(xy)
            dc_ = dist[cell]
            return float(dc_ + np.linalg.norm(self.grid.centre(cell) - np.asarray(xy)))
        return tot / wsum

    def shortest_path(self, start_xy, goal_xy) -> list[np.ndarray] | None:
        """A taut shortest route (world points) from the field's descent, or None."""
        dist, _, d = self._entry(goal_xy)
        cell = self.free_cell_near(start_xy)
        if not math.isfinite(dist[cell]):
            return None
        goal_cell = self.grid.cell_of(goal_xy)
        cells = [cell]
        rows, cols = dist.shape
        while cell != goal_cell and len(cells) < rows * cols:
            r, c = cell
            best = None  # the first in-grid neighbour of least distance, as min() picks it
            for dr, dc in NEIGH:
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols:
                    v = d[rr * cols + cc]
                    if best is None or v < best:
                        best, cell = v, (rr, cc)
            cells.append(cell)
        pts = [np.asarray(start_xy, dtype=np.float64)]
        pts += [self.grid.centre(cc) for cc in cells[1:-1]]
        pts.append(np.asarray(goal_xy, dtype=np.float64))
        return smooth_path(self.grid, pts)

    def lower_bound(self, start_xy, goal_xy, speed: float) -> float:
        """``(shortest-path length - goal_radius) / speed`` in seconds (inf: unreachable)."""
        path = self.shortest_path(start_xy, goal_xy)
        if path is None:
            return math.inf
        return max(path_length(path) - self.config.goal_radius, 0.0) / speed


def steep_cost(layout: dict, pts: np.ndarray, config) -> np.ndarray:
    """Per point: ``1 + config.steep_cost`` where the ground pushes harder than the grip there
    can hold (a bot cannot stand or turn on it: the pit's flanks), else 1."""
    from navbot.worlds.arena.terrain import Terrain

    t = Terrain(layout.get("terrain"))
    push = np.hypot(*t.slope_accel(pts).T) if t.has_hills else np.zeros(len(pts))
    grip = config.max_accel * t.surface_at(pts)[0]
    return np.where(push > grip, 1.0 + config.steep_cost, 1.0)


def components(blocked: np.ndarray) -> np.ndarray:
    """Connected components (8-connected, no corner cutting) of the free cells; -1 blocked."""
    rows, cols = blocked.shape
    lab = np.full(blocked.shape, -1, dtype=np.int64)
    k = 0
    for r0 in range(rows):
        for c0 in range(cols):
            if blocked[r0, c0] or lab[r0, c0] >= 0:
                continue
            stack = [(r0, c0)]
            lab[r0, c0] = k
            while stack:
                r, c = stack.pop()
                for dr, dc in NEIGH:
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < rows and 0 <= cc < cols) or blocked[rr, cc]:
                        continue
                    if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                        continue
                    if lab[rr, cc] < 0:
                        lab[rr, cc] = k
                        stack.append((rr, cc))
            k += 1
    return lab
