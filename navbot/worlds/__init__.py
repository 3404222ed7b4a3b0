"""Worlds: the analytic Mountain-Car and the pymunk worlds. One world per file."""

from navbot.worlds.mountain_car import MountainCar, velocity_heuristic

__all__ = ["MountainCar", "make_world", "velocity_heuristic"]

WORLDS = {
    "mountain-car": lambda **kw: MountainCar(continuous=False, **kw),
    "mountain-car-continuous": lambda **kw: MountainCar(continuous=True, **kw),
    "arena": lambda **kw: _arena(**kw),
    "hill": lambda **kw: _hill(continuous=False, **kw),
    "hill-continuous": lambda **kw: _hill(continuous=True, **kw),
}


def _hill(**kw):
    from navbot.worlds.hill import HillWorld  # lazy: pymunk loads only when a hill is built

    return HillWorld(**kw)


def _arena(**kw):
    from navbot.worlds.arena import Arena  # lazy: pymunk loads only when an arena is built

    return Arena(**kw)


def make_world(name: str, **kwargs):
    """Build a world by its scenario name; unknown names raise a ValueError listing the known."""
    if name not in WORLDS:
        raise ValueError(f"unknown world {name!r}; expected one of {sorted(WORLDS)}")
    return WORLDS[name](**kwargs)
