"""Rendering with pygame-ce: the only package (besides demos) that imports pygame.

``navbot.render.view`` holds the shared plumbing (render modes, PNG/GIF frames, text,
policy insets); one module per world draws it (``hill_view``, ...). Import the submodules
directly: importing this package does not import pygame.
"""

import os

from navbot.extras import require

# Before any submodule imports pygame: no greeting on stdout.
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
require("pygame", "rendering")

__all__: list[str] = []
