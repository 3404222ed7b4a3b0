"""Grid A*, distance fields and path smoothing against a brute-force shortest-path solver."""

import math

import numpy as np
import pytest

from navbot.planning.astar import (
    FieldSolver,
    Grid,
    astar,
    distance_field,
    line_of_sight,
    path_length,
    smooth_path,
)

SQ2 = math.sqrt(2.0)


def brute_distances(blocked: np.ndarray, goal) -> np.ndarray:
    """Bellman-Ford style relaxation to a fixed point: slow, obviously right."""
    rows, cols = blocked.shape
    d = np.full(blocked.shape, np.inf)
    d[goal] = 0.0
    changed = True
    while changed:
        changed = False
        for r in range(rows):
            for c in range(cols):
                if blocked[r, c]:
                    continue
                for dr in (-1, 0, 1):
                    for dc in (-1, 0, 1):
                        if not (dr or dc):
                            continue
                        rr, cc = r + dr, c + dc
                        if not (0 <= rr < rows and 0 <= cc < cols) or blocked[rr, cc]:
                            continue
                        if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                            continue
                        w = SQ2 if dr and dc else 1.0
                        if d[rr, cc] + w < d[r, c] - 1e-12:
                            d[r, c] = d[rr, cc] + w
                            changed = True
    return d


def path_cost(path, blocked) -> float:
    cost = 0.0
    for (r0, c0), (r1, c1) in zip(path, path[1:]):
        dr, dc = r1 - r0, c1 - c0
        assert max(abs(dr), abs(dc)) == 1, "steps must be 8-neighbour moves"
        assert not blocked[r1, c1]
        if dr and dc:
            assert not (blocked[r0 + dr, c0] or blocked[r0, c0 + dc]), "corner cut"
        cost += SQ2 if dr and dc else 1.0
    return cost


def random_grids(n: int, size=(9, 11), p=0.3, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.random(size) < p


def test_astar_is_optimal_against_brute_force():
    rng = np.random.default_rng(1)
    checked = unreachable = 0
    for blocked in random_grids(25):
        free = np.argwhere(~blocked)
        for _ in range(4):
            s = tuple(free[rng.integers(len(free))])
            g = tuple(free[rng.integers(len(free))])
            truth = brute_distances(blocked, g)[s]
            path = astar(Grid(blocked), s, g)
            if not math.isfinite(truth):
                assert path is None
                unreachable += 1
                continue
            assert path[0] == s and path[-1] == g
            assert path_cost(path, blocked) == pytest.approx(truth, abs=1e-9)
            checked += 1
    assert checked > 50 and unreachable > 0  # both branches exercised


def test_distance_fields_match_brute_force():
    for blocked in random_grids(6, seed=2):
        free = np.argwhere(~blocked)
        g = tuple(free[0])
        truth = brute_distances(blocked, g)
        grid = Grid(blocked)
        py = distance_field(grid, g)
        fast = FieldSolver(grid).field(g)
        fin = np.isfinite(truth)
        assert np.array_equal(np.isfinite(py), fin) and np.array_equal(np.isfinite(fast), fin)
        assert np.allclose(py[fin], truth[fin]) and np.allclose(fast[fin], truth[fin])


def test_astar_straight_and_diagonal_costs():
    grid = Grid(np.zeros((5, 7), dtype=bool))
    assert path_cost(astar(grid, (0, 0), (0, 6)), grid.blocked) == pytest.approx(6.0)
    assert path_cost(astar(grid, (0, 0), (4, 4)), grid.blocked) == pytest.approx(4 * SQ2)


def test_astar_refuses_blocked_or_outside_cells():
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[1, 1] = True
    grid = Grid(blocked)
    with pytest.raises(ValueError, match="blocked"):
        astar(grid, (1, 1), (3, 3))
    with pytest.raises(ValueError, match="outside"):
        astar(grid, (0, 0), (4, 0))
    with pytest.raises(ValueError, match="non-empty 2-D"):
        Grid(np.zeros(3, dtype=bool))


def test_smoothing_keeps_endpoints_shortens_and_stays_clear():
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[3:9, 5] = True
    grid = Grid(blocked, res=0.5)
    cells = astar(grid, (6, 1), (6, 10))
    pts = [grid.centre(c) for c in cells]
    smooth = smooth_path(grid, pts)
    assert np.allclose(smooth[0], pts[0]) and np.allclose(smooth[-1], pts[-1])
    assert path_length(smooth) <= path_length(pts) + 1e-9
    assert len(smooth) < len(pts)
    for a, b in zip(smooth, smooth[1:]):
        assert line_of_sight(grid, a, b)
    assert not line_of_sight(grid, grid.centre((6, 1)), grid.centre((6, 10)))


def test_cell_costs_reroute_astar_and_fields_alike_and_block_the_sight():
    blocked = np.zeros((9, 11), dtype=bool)
    cost = np.ones((9, 11))
    cost[1:8, 5] = 6.0  # a costly band across the middle, open at rows 0 and 8
    grid = Grid(blocked, cost=cost)
    path = astar(grid, (4, 1), (4, 9))
    assert all(cost[c] == 1.0 for c in path)  # around the band, not through it
    d = distance_field(grid, (4, 9))
    fast = FieldSolver(grid).field((4, 9))
    assert np.allclose(d, fast)
    cost_of = sum(grid.move_cost(a, b, SQ2 if a[0] != b[0] and a[1] != b[1] else 1.0)
                  for a, b in zip(path, path[1:]))  # fmt: skip
    assert cost_of == pytest.approx(d[4, 1])
    assert not line_of_sight(grid, grid.centre((4, 1)), grid.centre((4, 9)))
    assert line_of_sight(Grid(blocked), Grid(blocked).centre((4, 1)), grid.centre((4, 9)))
    for bad in (np.zeros((9, 11)), np.ones((3, 3)), np.full((9, 11), np.nan)):
        with pytest.raises(ValueError, match="grid cost"):
            Grid(blocked, cost=bad)
    assert np.array_equal(grid.opaque, cost > 1.0) and not Grid(blocked).opaque.any()
    with pytest.raises(TypeError):
        Grid(blocked, opaque=blocked)  # derived from blocked and cost, never given


def test_the_slopes_route_keeps_off_the_pit_with_steep_cost():
    from navbot.worlds.arena import Arena

    kw = {"layout": "slopes", "route_hint": True, "hint_sight": 3.0}
    plain, steep = Arena(kw), Arena({**kw, "steep_cost": 4.0})
    across = ((8.0, 3.5), (8.0, 8.5))  # straight over the pit at (8, 6)
    pit = np.array([8.0, 6.0])

    def nearest(w):  # the route's closest approach to the pit's centre
        pts = w.shortest_path(*across)
        dense = np.concatenate([np.linspace(a, b, 50) for a, b in zip(pts[:-1], pts[1:])])
        return np.hypot(*(dense - pit).T).min()

    assert nearest(plain) < 0.1  # the geometric route crosses the pit
    assert nearest(steep) > 1.3  # off its steep flank (0.45-1.55 m from the centre)
    assert steep.lower_bound(*across) > plain.lower_bound(*across)
    assert plain.grid.cost is None and (steep.grid.cost > 1).any()
    with pytest.raises(ValueError, match="steep_cost"):
        Arena({**kw, "steep_cost": -1.0})
