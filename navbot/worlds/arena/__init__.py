"""The navigation arena (see ``navbot.worlds.arena.world``), one module per concept:

``config`` (ArenaConfig), ``navgrid`` (planning grid, regions, geodesics, route hint),
``sensors`` (frame and rays), ``bodies`` (bot bodies and their control joints) and
``world`` (the Arena: building, goals, changes and the step).
"""

from navbot.worlds.arena.config import ArenaConfig
from navbot.worlds.arena.world import Arena

__all__ = ["Arena", "ArenaConfig"]
