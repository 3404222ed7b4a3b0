"""The navigation arena (see ``navbot.worlds.arena.world``), one module per concept:

``config`` (ArenaConfig), ``navgrid`` (planning grid, regions, geodesics, route hint),
``sensors`` (frame and rays), ``bodies`` (bot bodies and their control joints) and
``world`` (the Arena: building, goals, changes and the step).
"""

from navbot.extras import require

require("pymunk", "the arena")  # before any submodule imports it

from navbot.worlds.arena.config import ArenaConfig  # noqa: E402
from navbot.worlds.arena.world import Arena  # noqa: E402

__all__ = ["Arena", "ArenaConfig"]
