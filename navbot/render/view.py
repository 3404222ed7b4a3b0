"""Shared pygame plumbing for every world's view: one surface, three render modes.

``render_mode`` follows Gymnasium:

- ``None``: nothing is drawn (a world holding no ``View`` at all is the cheapest);
- ``"rgb_array"``: an off-screen surface; :meth:`View.present` returns an ``(h, w, 3)``
  uint8 array. No window, no display needed, never sleeps;
- ``"human"``: a window; :meth:`View.present` flips it, pumps events and ticks the clock
  to ``fps`` (the only mode that sleeps).

Headless runs: ``SDL_VIDEODRIVER=dummy`` is set by :func:`init_display` unless a display is
really wanted, and only ``pygame.display.init()`` / ``pygame.font.init()`` are called, never
``pygame.init()`` (which would also open audio). Frames can be saved as PNG files
(:meth:`View.save_png`, or every ``record_every`` frames into ``frames_dir``) and collected
into an animated GIF with pillow (:func:`save_gif`).

A world view subclasses nothing: it owns a ``View`` and draws on ``view.surface`` between
``view.begin()`` and ``view.present()``. Helpers here: :func:`draw_text`,
:func:`draw_policy_map` (a greedy-policy inset over two state dimensions), :func:`to_screen`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame  # noqa: E402

__all__ = [
    "RENDER_MODES",
    "View",
    "init_display",
    "gif_clips",
    "surface_to_array",
    "draw_text",
    "draw_policy_map",
    "action_colors",
    "to_screen",
    "save_gif",
]

RENDER_MODES = (None, "human", "rgb_array")

BACKGROUND = (245, 245, 240)
INK = (30, 30, 30)
# Discrete action colours: back / idle / forward, then extra ones for larger action sets.
ACTION_PALETTE = (
    (214, 69, 65),
    (200, 200, 200),
    (52, 120, 205),
    (70, 170, 90),
    (235, 160, 40),
    (140, 90, 180),
)


def check_render_mode(render_mode) -> str | None:
    if render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
    return render_mode


def init_display(headless: bool) -> None:
    """Initialise only what a view needs; headless forces SDL's dummy video driver."""
    if headless:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    if not pygame.display.get_init():
        pygame.display.init()
    if not pygame.font.get_init():
        pygame.font.init()


def surface_to_array(surface: pygame.Surface) -> np.ndarray:
    """The surface's pixels as a fresh ``(height, width, 3)`` uint8 array."""
    return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2)))


_FONTS: dict[int, pygame.font.Font] = {}


def draw_text(
    surface: pygame.Surface,
    text: str,
    pos: tuple[int, int],
    size: int = 16,
    color: tuple[int, int, int] = INK,
) -> pygame.Rect:
    """Draw one line of text with pygame's bundled default font; returns its rectangle."""
    if not pygame.font.get_init():
        pygame.font.init()
    font = _FONTS.get(size)
    if font is None:
        font = _FONTS[size] = pygame.font.Font(None, size)
    img = font.render(text, True, color)
    return surface.blit(img, pos)


def to_screen(
    points: np.ndarray, world_rect: Sequence[float], screen_rect: pygame.Rect
) -> np.ndarray:
    """Map world points ``(n, 2)`` (y up) into ``screen_rect`` pixels (y down).

    ``world_rect`` is ``(x_min, y_min, x_max, y_max)`` in world units.
    """
    x0, y0, x1, y1 = world_rect
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    sx = screen_rect.left + (p[:, 0] - x0) / (x1 - x0) * screen_rect.width
    sy = screen_rect.bottom - (p[:, 1] - y0) / (y1 - y0) * screen_rect.height
    return np.stack([sx, sy], axis=1)


def action_colors(actions: np.ndarray) -> np.ndarray:
    """RGB colours ``(n, 3)`` for a batch of actions.

    Integer actions index :data:`ACTION_PALETTE`; continuous actions (first component in
    [-1, 1]) blend from the first colour (-1) through grey (0) to the third (+1).
    """
    a = np.asarray(actions)
    pal = np.asarray(ACTION_PALETTE, dtype=np.float64)
    if np.issubdtype(a.dtype, np.integer):
        return pal[np.mod(a.reshape(-1), len(pal))].astype(np.uint8)
    u = np.clip(a.reshape(len(a), -1)[:, 0], -1.0, 1.0)[:, None]
    neg = pal[1] + (pal[0] - pal[1]) * (-np.minimum(u, 0.0))
    pos = pal[1] + (pal[2] - pal[1]) * np.maximum(u, 0.0)
    return np.where(u < 0, neg, pos).astype(np.uint8)


def draw_policy_map(
    surface: pygame.Surface,
    rect: pygame.Rect,
    policy: Callable[[np.ndarray], np.ndarray],
    low: Sequence[float],
    high: Sequence[float],
    n: int = 40,
    dims: tuple[int, int] = (0, 1),
    fixed: Sequence[float] | None = None,
    marker: Sequence[float] | None = None,
    title: str | None = None,
) -> np.ndarray:
    """Draw a batch policy's actions over an ``n x n`` grid of two state dimensions.

    ``low``/``high`` bound the full state; ``dims`` picks the two shown (x across, y up);
    the other dimensions take ``fixed`` (default: the box centre). ``marker`` (a full state)
    is drawn as a dot. Returns the ``(n, n)``-cell action array (rows = y from the bottom).
    """
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"policy map needs an integer n >= 2, got {n!r}")
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    base = (low + high) / 2.0 if fixed is None else np.asarray(fixed, dtype=np.float64).copy()
    i, j = dims
    cx = low[i] + (np.arange(n) + 0.5) * (high[i] - low[i]) / n
    cy = low[j] + (np.arange(n) + 0.5) * (high[j] - low[j]) / n
    gx, gy = np.meshgrid(cx, cy)  # rows = y
    states = np.repeat(base[None, :], n * n, axis=0)
    states[:, i] = gx.reshape(-1)
    states[:, j] = gy.reshape(-1)
    actions = np.asarray(policy(states))
    colors = action_colors(actions).reshape(n, n, 3)
    # surfarray wants (width, height); flip rows so that y grows upwards on screen.
    cells = pygame.surfarray.make_surface(np.transpose(colors[::-1], (1, 0, 2)))
    surface.blit(pygame.transform.scale(cells, rect.size), rect.topleft)
    pygame.draw.rect(surface, INK, rect, 1)
    if marker is not None:
        m = np.asarray(marker, dtype=np.float64)
        px = rect.left + (m[i] - low[i]) / (high[i] - low[i]) * rect.width
        py = rect.bottom - (m[j] - low[j]) / (high[j] - low[j]) * rect.height
        if rect.collidepoint(px, py):
            pygame.draw.circle(surface, (0, 0, 0), (int(px), int(py)), 4)
            pygame.draw.circle(surface, (255, 255, 255), (int(px), int(py)), 2)
    if title:
        draw_text(surface, title, (rect.left, rect.top - 16), 16)
    k = actions.reshape(n * n, -1)[:, 0] if actions.ndim > 1 else actions
    return k.reshape(n, n)


class View:
    """One drawing surface: a window (``"human"``) or off-screen (``"rgb_array"``).

    ``frames_dir`` with ``record_every = k`` saves every k-th presented frame as
    ``frame_00000.png``...; ``keep_frames`` keeps presented arrays in ``self.frames`` (for
    :func:`save_gif`). ``closed`` turns True when the user closes the window.
    """

    def __init__(
        self,
        size: tuple[int, int] = (800, 500),
        render_mode: str | None = "rgb_array",
        title: str = "navbot",
        fps: int = 30,
        frames_dir: str | os.PathLike | None = None,
        record_every: int = 1,
        keep_frames: bool = False,
    ):
        check_render_mode(render_mode)
        if render_mode is None:
            raise ValueError("View needs render_mode 'human' or 'rgb_array'; None draws nothing")
        w, h = size
        if not (isinstance(w, int) and isinstance(h, int) and w > 0 and h > 0):
            raise ValueError(f"view size must be two positive integers, got {size!r}")
        if not isinstance(fps, int) or fps < 1:
            raise ValueError(f"fps must be an integer >= 1, got {fps!r}")
        if not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
        self.render_mode = render_mode
        self.size = (w, h)
        self.fps = fps
        self.frames_dir = Path(frames_dir) if frames_dir is not None else None
        self.record_every = record_every
        self.keep_frames = keep_frames
        self.frames: list[np.ndarray] = []
        self.frame_count = 0
        self.closed = False
        self.saved: list[Path] = []
        init_display(headless=render_mode != "human")
        if render_mode == "human":
            self._window = pygame.display.set_mode(self.size)
            pygame.display.set_caption(title)
            self.surface = self._window
            self._clock = pygame.time.Clock()
        else:
            self._window = None
            self.surface = pygame.Surface(self.size)
            self._clock = None
        if self.frames_dir is not None:
            self.frames_dir.mkdir(parents=True, exist_ok=True)

    @property
    def rect(self) -> pygame.Rect:
        return self.surface.get_rect()

    def begin(self, color: tuple[int, int, int] = BACKGROUND) -> pygame.Surface:
        """Clear the surface for a new frame and return it."""
        self.surface.fill(color)
        return self.surface

    def present(self) -> np.ndarray | None:
        """Finish a frame: show it (human) or return its pixels (rgb_array); record it."""
        out = None
        if self.render_mode == "human":
            for event in pygame.event.get():
                if event.type == pygame.QUIT or (
                    event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE
                ):
                    self.closed = True
            pygame.display.flip()
            self._clock.tick(self.fps)
        else:
            out = surface_to_array(self.surface)
        if self.keep_frames:
            self.frames.append(out if out is not None else surface_to_array(self.surface))
        if self.frames_dir is not None and self.frame_count % self.record_every == 0:
            self.saved.append(self.save_png(self.frames_dir / f"frame_{self.frame_count:05d}.png"))
        self.frame_count += 1
        return out

    def save_png(self, path: str | os.PathLike) -> Path:
        """Save the current surface as a PNG file (parent folders are created)."""
        path = Path(path)
        if path.suffix.lower() != ".png":
            raise ValueError(f"frame path must end in .png, got {str(path)!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        pygame.image.save(self.surface, str(path))
        return path

    def close(self) -> None:
        if self._window is not None:
            pygame.display.quit()
            self._window = None
        self.closed = True


def gif_clips(
    total_steps: int,
    step_seconds: float,
    clips: int = 3,
    clip_seconds: float = 3.0,
    max_fps: int = 20,
):
    """Which steps a GIF keeps so that it plays at the simulation's own speed.

    ``clips`` clips of ``clip_seconds`` simulated seconds, spread evenly from the start to
    the end of a run of ``total_steps`` steps of ``step_seconds`` each (the whole run if it
    is shorter). Returns ``(keep, fps)``: ``keep(t)`` is True for the steps to draw.
    """
    if total_steps < 1 or step_seconds <= 0:
        raise ValueError(f"gif_clips needs steps >= 1 and a step time > 0, got {total_steps}")
    every = max(1, math.ceil(1.0 / (step_seconds * max_fps)))
    fps = max(1, round(1.0 / (step_seconds * every)))
    length = max(1, round(clip_seconds / step_seconds))
    if total_steps <= clips * length:
        starts = [0]
        length = total_steps
    else:
        starts = [round(k * (total_steps - length) / max(clips - 1, 1)) for k in range(clips)]

    def keep(t: int) -> bool:
        return any(s <= t < s + length and (t - s) % every == 0 for s in starts)

    return keep, fps


def save_gif(
    frames: Sequence[np.ndarray], path: str | os.PathLike, fps: int = 15, loop: int = 0
) -> Path:
    """Write ``(h, w, 3)`` uint8 frames as an animated GIF with pillow."""
    from PIL import Image

    if len(frames) == 0:
        raise ValueError("save_gif needs at least one frame")
    if not isinstance(fps, int) or fps < 1:
        raise ValueError(f"fps must be an integer >= 1, got {fps!r}")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"GIF path must end in .gif, got {str(path)!r}")
    images = []
    for k, f in enumerate(frames):
        f = np.asarray(f)
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(f"frame {k} must be an (h, w, 3) uint8 array, got {f.shape} {f.dtype}")
        images.append(Image.fromarray(f).convert("P", palette=Image.Palette.ADAPTIVE))
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=loop
    )
    return path
