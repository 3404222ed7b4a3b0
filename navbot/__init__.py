"""navbot: case-based continuous reinforcement learning for video-game bot navigation.

``from navbot import NavBrain`` is the entry point for games. The import is lazy, so
``import navbot`` stays light (no learners, no pygame, no pymunk).
"""

from __future__ import annotations

from navbot.kernels import configure_cache as _configure_cache

__all__ = ["NavBrain"]

_configure_cache()  # before numba is imported: a writable kernel cache for installed copies


def __getattr__(name: str):
    if name == "NavBrain":
        from navbot.brain import NavBrain

        return NavBrain
    raise AttributeError(f"module 'navbot' has no attribute {name!r}")
