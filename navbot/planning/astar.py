"""Grid planning: an occupancy grid inflated by the bot radius, A*, distance fields, smoothing.

The grid is a boolean array ``blocked[row, col]`` over cell centres; cell ``(r, c)`` has its
centre at ``origin + ((c + 0.5) * res, (r + 0.5) * res)``. Moves are 8-connected with
octile costs (1 or sqrt 2 cells, times the mean of the two cells' ``cost`` factors when the
grid has them); a diagonal move may not cut a blocked corner. A* uses the
octile heuristic, which is admissible and consistent for these costs, so its paths are
shortest on the grid. ``smooth_path`` then pulls the grid path taut with line-of-sight tests
(string pulling), which removes most of the 8-direction zig-zag.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "FieldSolver",
    "Grid",
    "astar",
    "distance_field",
    "line_of_sight",
    "path_length",
    "smooth_path",
]

SQRT2 = math.sqrt(2.0)
_MOVES = (
    (-1, 0, 1.0),
    (1, 0, 1.0),
    (0, -1, 1.0),
    (0, 1, 1.0),
    (-1, -1, SQRT2),
    (-1, 1, SQRT2),
    (1, -1, SQRT2),
    (1, 1, SQRT2),
)


@dataclass
class Grid:
    """An occupancy grid: ``blocked[row, col]``, cell size ``res``, lower-left ``origin``."""

    blocked: np.ndarray
    """True where the (inflated) obstacles cover the cell centre"""
    res: float = 1.0
    """cell size in world units"""
    origin: tuple[float, float] = (0.0, 0.0)
    """world coordinates of the grid's lower-left corner"""
    cost: np.ndarray | None = None
    """per-cell cost factor >= 1 of moving through the cell (a move costs its length times
    the mean of its two cells' factors); None: 1 everywhere (the geometric shortest path)"""
    opaque: np.ndarray = field(init=False, repr=False)
    """cells a line of sight may not cross: the blocked ones, and those whose cost exceeds 1
    (a taut route does not cut across costly ground); derived from blocked and cost"""

    def __post_init__(self) -> None:
        b = np.asarray(self.blocked)
        if b.ndim != 2 or b.size == 0:
            raise ValueError(f"grid blocked must be a non-empty 2-D array, got shape {b.shape}")
        self.blocked = b.astype(bool)
        if not (self.res > 0 and math.isfinite(self.res)):
            raise ValueError(f"grid res must be a finite number > 0, got {self.res!r}")
        if self.cost is not None:
            k = np.asarray(self.cost, dtype=np.float64)
            if k.shape != b.shape or not np.all(np.isfinite(k)) or k.min() < 1.0:
                raise ValueError(
                    f"grid cost must be finite factors >= 1 of shape {b.shape}, got shape "
                    f"{k.shape}, min {np.min(k) if k.size else None}"
                )
            self.cost = k
        self.opaque = self.blocked if self.cost is None else self.blocked | (self.cost > 1.0)

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape  # type: ignore[return-value]

    def cell_of(self, xy) -> tuple[int, int]:
        """The (row, col) containing world point ``xy`` (clipped to the grid)."""
        x, y = float(xy[0]), float(xy[1])
        c = int(math.floor((x - self.origin[0]) / self.res))
        r = int(math.floor((y - self.origin[1]) / self.res))
        rows, cols = self.shape
        return min(max(r, 0), rows - 1), min(max(c, 0), cols - 1)

    def centre(self, cell) -> np.ndarray:
        r, c = cell
        return np.array(
            [self.origin[0] + (c + 0.5) * self.res, self.origin[1] + (r + 0.5) * self.res]
        )

    def free(self, cell) -> bool:
        r, c = cell
        rows, cols = self.shape
        return 0 <= r < rows and 0 <= c < cols and not self.blocked[r, c]

    @classmethod
    def from_clearance(
        cls, clearance: np.ndarray, inflate: float, res: float, origin=(0.0, 0.0), cost=None
    ):
        """Cells whose centre lies closer than ``inflate`` to an obstacle are blocked."""
        return cls(np.asarray(clearance) < inflate, res, tuple(origin), cost)

    def move_cost(self, a, b, w: float) -> float:
        """The cost of the move of length ``w`` (cells) from cell ``a`` to ``b``."""
        if self.cost is None:
            return w
        return w * 0.5 * (float(self.cost[a]) + float(self.cost[b]))


def _neighbours(blocked: np.ndarray, r: int, c: int):
    rows, cols = blocked.shape
    for dr, dc, w in _MOVES:
        nr, nc = r + dr, c + dc
        if not (0 <= nr < rows and 0 <= nc < cols) or blocked[nr, nc]:
            continue
        if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
            continue  # no corner cutting
        yield nr, nc, w


def _check_cell(grid: Grid, cell, name: str) -> tuple[int, int]:
    try:
        r, c = int(cell[0]), int(cell[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{name} must be a (row, col) pair, got {cell!r}") from exc
    rows, cols = grid.shape
    if not (0 <= r < rows and 0 <= c < cols):
        raise ValueError(f"{name} {cell!r} lies outside the {rows}x{cols} grid")
    if grid.blocked[r, c]:
        raise ValueError(f"{name} {cell!r} is a blocked cell")
    return r, c


def _octile(a, b) -> float:
    dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
    return (SQRT2 - 1.0) * min(dr, dc) + max(dr, dc)


def astar(grid: Grid, start, goal) -> list[tuple[int, int]] | None:
    """Shortest 8-connected path of cells from ``start`` to ``goal`` (inclusive), or None.

    Ties break on insertion order, so the result is deterministic.
    """
    s = _check_cell(grid, start, "A* start")
    g = _check_cell(grid, goal, "A* goal")
    blocked = grid.blocked
    plain = grid.cost is None  # a move costs its length: skip the per-neighbour call
    best = {s: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    heap = [(_octile(s, g), 0, 0.0, s)]
    count = 1
    closed = set()
    while heap:
        _, _, cost, cell = heapq.heappop(heap)
        if cell in closed:
            continue
        if cell == g:
            path = [cell]
            while cell in parent:
                cell = parent[cell]
                path.append(cell)
            return path[::-1]
        closed.add(cell)
        for nr, nc, w in _neighbours(blocked, *cell):
            n = (nr, nc)
            nc_cost = cost + (w if plain else grid.move_cost(cell, n, w))
            if nc_cost < best.get(n, math.inf) - 1e-12:
                best[n] = nc_cost
                parent[n] = cell
                heapq.heappush(heap, (nc_cost + _octile(n, g), count, nc_cost, n))
                count += 1
    return None


def distance_field(grid: Grid, goal) -> np.ndarray:
    """Grid distance (in cells) from every cell to ``goal``; inf where unreachable or blocked."""
    g = _check_cell(grid, goal, "distance-field goal")
    blocked = grid.blocked
    plain = grid.cost is None
    dist = np.full(grid.shape, np.inf)
    dist[g] = 0.0
    heap = [(0.0, g)]
    while heap:
        d, cell = heapq.heappop(heap)
        if d > dist[cell]:
            continue
        for nr, nc, w in _neighbours(blocked, *cell):
            nd = d + (w if plain else grid.move_cost(cell, (nr, nc), w))
            if nd < dist[nr, nc]:
                dist[nr, nc] = nd
                heapq.heappush(heap, (nd, (nr, nc)))
    return dist


def line_of_sight(grid: Grid, a, b) -> bool:
    """True if the straight segment between world points ``a`` and ``b`` crosses no blocked cell.

    Sampled every half cell: fine enough for obstacles inflated to at least one cell.
    """
    ax, ay = float(a[0]), float(a[1])
    dx, dy = float(b[0]) - ax, float(b[1]) - ay
    n = max(int(math.ceil(math.hypot(dx, dy) / (0.5 * grid.res))), 1)
    # plain floats in the order numpy used (t = k * (1 / n), last t exactly 1): the same
    # cells bit for bit, and no array set-up for segments of a few samples
    step, res, ox, oy = 1.0 / n, grid.res, grid.origin[0], grid.origin[1]
    R, C = grid.shape
    blocked = grid.opaque
    floor = math.floor
    for k in range(n + 1):
        t = 1.0 if k == n else k * step
        c = floor((ax + t * dx - ox) / res)
        r = floor((ay + t * dy - oy) / res)
        if r < 0 or r >= R or c < 0 or c >= C or blocked[r, c]:
            return False
    return True


def smooth_path(grid: Grid, points: list) -> list[np.ndarray]:
    """String-pull a polyline of world points: keep a point only where line of sight breaks."""
    pts = [np.asarray(p, dtype=np.float64) for p in points]
    if len(pts) <= 2:
        return pts
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not line_of_sight(grid, pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return out


def path_length(points) -> float:
    """Total length of a polyline of world points."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


class FieldSolver:
    """Distance fields on one grid through scipy's C Dijkstra (the pure-Python
    ``distance_field`` is the reference; this one is ~50x faster and agrees with it)."""

    def __init__(self, grid: Grid):
        from scipy.sparse import csr_matrix

        self.grid = grid
        blocked = grid.blocked
        rows, cols = blocked.shape
        idx = np.arange(rows * cols).reshape(rows, cols)
        src, dst, wts = [], [], []
        for dr, dc, w in _MOVES:
            r0, r1 = max(0, -dr), rows - max(0, dr)
            c0, c1 = max(0, -dc), cols - max(0, dc)
            ok = ~blocked[r0:r1, c0:c1] & ~blocked[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
            if dr and dc:  # no corner cutting
                ok &= ~blocked[r0 + dr : r1 + dr, c0:c1] & ~blocked[r0:r1, c0 + dc : c1 + dc]
            src.append(idx[r0:r1, c0:c1][ok])
            dst.append(idx[r0 + dr : r1 + dr, c0 + dc : c1 + dc][ok])
            if grid.cost is None:
                wts.append(np.full(int(ok.sum()), w))
            else:
                k = grid.cost
                k_src, k_dst = k[r0:r1, c0:c1][ok], k[r0 + dr : r1 + dr, c0 + dc : c1 + dc][ok]
                wts.append(w * 0.5 * (k_src + k_dst))
        n = rows * cols
        self.graph = csr_matrix(
            (np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))), shape=(n, n)
        )

    def field(self, goal) -> np.ndarray:
        from scipy.sparse.csgraph import dijkstra

        g = _check_cell(self.grid, goal, "distance-field goal")
        rows, cols = self.grid.shape
        d = dijkstra(self.graph, directed=True, indices=g[0] * cols + g[1])
        return d.reshape(rows, cols)
