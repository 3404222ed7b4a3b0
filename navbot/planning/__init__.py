"""Planning baselines: grid A* with path smoothing, and a steering controller."""

from navbot.planning.astar import Grid, astar, distance_field, line_of_sight, smooth_path

__all__ = ["Grid", "astar", "distance_field", "line_of_sight", "smooth_path"]
