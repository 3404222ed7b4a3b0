"""Rendering: headless pygame views, frames as arrays, PNG and GIF files, the hill view."""

from __future__ import annotations

import numpy as np
import pygame
import pytest
from PIL import Image

from navbot.render.hill_view import HillView
from navbot.render.view import (
    ACTION_PALETTE,
    View,
    action_colors,
    draw_policy_map,
    save_gif,
    to_screen,
)
from navbot.worlds.hill import HillWorld


def by_velocity(states: np.ndarray) -> np.ndarray:
    return np.where(states[:, 1] >= 0.0, 2, 0).astype(np.int64)


def test_rgb_array_view_is_off_screen_and_returns_frames():
    view = View((120, 80), "rgb_array")
    assert view.surface is not pygame.display.get_surface()  # off-screen, not a window
    view.begin((10, 20, 30))
    frame = view.present()
    assert frame.shape == (80, 120, 3) and frame.dtype == np.uint8
    assert (frame == [10, 20, 30]).all()


def test_policy_map_colours_cells_by_action_with_y_up():
    view = View((100, 100), "rgb_array")
    surface = view.begin()
    cells = draw_policy_map(surface, pygame.Rect(0, 0, 100, 100), by_velocity, [-1, -1], [1, 1], 10)
    assert cells.shape == (10, 10) and (cells[:5] == 0).all() and (cells[5:] == 2).all()
    frame = view.present()
    assert tuple(frame[20, 50]) == ACTION_PALETTE[2]  # top of the inset: v > 0, push right
    assert tuple(frame[80, 50]) == ACTION_PALETTE[0]  # bottom: v < 0, push left


def test_continuous_actions_blend_and_screen_mapping_flips_y():
    cols = action_colors(np.array([[-1.0], [0.0], [1.0]]))
    assert [tuple(c) for c in cols] == [ACTION_PALETTE[0], ACTION_PALETTE[1], ACTION_PALETTE[2]]
    px = to_screen([[0.0, 0.0], [10.0, 5.0]], (0, 0, 10, 5), pygame.Rect(0, 0, 200, 100))
    assert px.tolist() == [[0.0, 100.0], [200.0, 0.0]]


def test_png_frames_and_gif(tmp_path):
    view = View((64, 48), "rgb_array", frames_dir=tmp_path / "f", record_every=2, keep_frames=True)
    for k in range(5):
        view.begin((40 * k, 0, 0))
        view.present()
    assert [p.name for p in view.saved] == ["frame_00000.png", "frame_00002.png", "frame_00004.png"]
    png = np.asarray(Image.open(view.saved[1]).convert("RGB"))
    assert png.shape == (48, 64, 3) and tuple(png[0, 0]) == (80, 0, 0)
    gif = save_gif(view.frames, tmp_path / "a.gif", fps=10)
    with Image.open(gif) as im:
        assert im.n_frames == 5


def test_human_mode_uses_a_window_on_the_dummy_driver():
    view = View((50, 40), "human", fps=1000)
    try:
        assert view.surface is pygame.display.get_surface()
        view.begin()
        assert view.present() is None and not view.closed
    finally:
        view.close()
    assert pygame.display.get_surface() is None


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: View(render_mode="window"), "render_mode"),
        (lambda: View(render_mode=None), "render_mode"),
        (lambda: View((0, 10)), "size"),
        (lambda: View(fps=0), "fps"),
        (lambda: View(record_every=0), "record_every"),
        (lambda: save_gif([], "x.gif"), "at least one frame"),
        (lambda: save_gif([np.zeros((4, 4, 3), np.uint8)], "x.png"), "end in .gif"),
        (lambda: save_gif([np.zeros((4, 4), np.uint8)], "x.gif"), "frame 0"),
        (lambda: View().save_png("x.jpg"), "end in .png"),
    ],
)
def test_bad_view_arguments_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_hill_world_renders_headless_and_shows_the_car_moving():
    world = HillWorld()
    world.attach_view(HillView())  # the caller attaches the view; the world builds none
    world.reset(options={"state": (-10.0, 0.0)})
    world.policy = by_velocity
    first = world.render()
    assert first.shape == (400, 800, 3) and first.dtype == np.uint8
    world.set_state((3.0, 1.0))
    second = world.render()
    assert not np.array_equal(first, second)
    world.close()
    assert HillWorld().render() is None  # no view, nothing drawn


def test_hill_view_draws_a_given_policy_and_lines(tmp_path):
    world = HillWorld()
    world.reset(options={"state": (-8.0, 2.0)})
    world.step(2)
    view = HillView(size=(400, 250))
    plain = view.draw(world)
    with_inset = view.draw(world, policy=by_velocity, lines=["episode 3", "cases 120"])
    assert plain.shape == (250, 400, 3)
    assert not np.array_equal(plain, with_inset)
    inset = with_inset[view.inset.top + 2 : view.inset.top + 10, view.inset.left + 5]
    assert (inset == ACTION_PALETTE[2]).all()  # top rows of the inset: v > 0 -> push right
    path = view.save_png(tmp_path / "hill.png")
    assert Image.open(path).size == (400, 250)


def test_headless_demo_writes_frames_and_a_curve(tmp_path):
    import importlib.util
    from pathlib import Path

    # the demo's main in this process (its kernels are loaded already), not a new interpreter
    demo = Path(__file__).resolve().parents[1] / "demos" / "hill_car.py"
    spec = importlib.util.spec_from_file_location("hill_car_demo", demo)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    argv = ["--headless", "--steps", "400", "--eval-every", "200", "--eval-grid", "4"]
    assert module.main([*argv, "--frames", "2", "--gif", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [
        "curve.csv",
        "curve.png",
        "final.png",
        "frame_0000200.png",
        "frame_0000400.png",
        "hill.gif",
    ]
    rows = (tmp_path / "curve.csv").read_text().splitlines()
    assert rows[0].startswith("steps,episodes,mean_steps") and len(rows) == 4


def test_gif_clips_play_at_the_simulation_rate_and_span_the_run():
    from navbot.render.view import gif_clips

    keep, fps = gif_clips(30000, 0.1, clips=3, clip_seconds=3.0)
    kept = [t for t in range(30000) if keep(t)]
    assert fps == 10 and len(kept) == 90
    assert kept[0] == 0 and kept[-1] == 29999 and 14985 <= kept[45] <= 15015
    keep, fps = gif_clips(20, 1 / 60, clip_seconds=3.0)  # shorter than the clips: all of it
    assert fps == 20 and [t for t in range(20) if keep(t)] == list(range(0, 20, 3))
