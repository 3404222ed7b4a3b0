"""Rendering with pygame-ce: the only package (besides demos) that imports pygame.

``navbot.render.view`` holds the shared plumbing (render modes, PNG/GIF frames, text,
policy insets); one module per world draws it (``hill_view``, ...). Import the submodules
directly: importing this package does not import pygame.
"""

__all__: list[str] = []
