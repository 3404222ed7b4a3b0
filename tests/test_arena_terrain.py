"""Arena terrain and vehicles: ice, slopes, currents, the car body, mid-run terrain changes."""

import math

import numpy as np
import pytest

from navbot.worlds.arena import Arena

OPEN = {"name": "t", "size": [12, 8], "boxes": [], "circles": [], "doors": []}


def bot(terrain=None, spawn=(2.0, 4.0), **kw):
    layout = {**OPEN, "terrain": terrain} if terrain is not None else OPEN
    w = Arena({"layout": layout, "n_bots": 1, "spawn": [list(spawn)], "goal_min_dist": 1, **kw})
    w.set_goal(0, [11.0, 7.0])
    return w


def run(w, action, steps):
    for _ in range(steps):
        w.step(np.array([action], dtype=np.float64))


def test_ice_is_faster_but_slides_further():
    out = {}
    for surface in ("ground", "ice"):
        layout = {**OPEN, "size": [30, 8], "terrain": {"surface": surface}}
        w = Arena({"layout": layout, "n_bots": 1, "spawn": [[1.0, 4.0]]})
        w.set_goal(0, [29.0, 4.0])  # the frame's +x is world +x
        run(w, [1.0, 0.0], 40)  # 2.7 s: top speed on both
        top = float(w.velocities()[0, 0])
        x0 = float(w.positions()[0, 0])
        run(w, [0.0, 0.0], 30)
        out[surface] = (top, float(w.positions()[0, 0]) - x0)
    assert out["ground"][0] == pytest.approx(3.0, abs=0.05)
    assert out["ice"][0] == pytest.approx(4.8, abs=0.1)
    assert out["ice"][1] > 4 * out["ground"][1]  # braking distance v^2 / 2a: 4.8^2/4.8 vs 0.375


def test_steep_flank_pushes_a_resting_bot_downhill_a_gentle_one_does_not():
    for height, slides in ((2.4, True), (0.5, False)):
        w = bot({"hills": [{"center": [6.0, 4.0], "radius": 2.0, "height": height}]}, (5.0, 4.0))
        run(w, [0.0, 0.0], 15)
        moved = 5.0 - float(w.positions()[0, 0])
        assert (moved > 0.1) is slides, (height, moved)


def test_slope_input_points_downhill_in_the_bot_frame():
    w = bot(
        {"hills": [{"center": [6.0, 4.0], "radius": 2.0, "height": 2.0}]},
        (5.0, 4.0),
        terrain_obs=["slope", "ahead", "grip"],
    )
    w.bots[0].goal = np.array([11.0, 4.0])  # frame +x = world +x = uphill
    names = w.observation_space.names
    o = w.observe()[0]
    assert o[names.index("slope_x")] < -0.2 and abs(o[names.index("slope_y")]) < 1e-9
    assert o[names.index("ahead")] > 0.2 and o[names.index("grip")] == 1.0
    assert w.observation_space.contains(o)


def test_a_conveyor_carries_an_idle_bot_and_reverses_mid_run():
    belt = {"currents": [{"name": "belt", "rect": [0, 0, 12, 8], "velocity": [0.0, 1.0]}]}
    w = bot(belt)
    run(w, [0.0, 0.0], 15)
    assert w.velocities()[0, 1] == pytest.approx(1.0, abs=0.02)
    w.set_current("belt")
    run(w, [0.0, 0.0], 15)
    assert w.velocities()[0, 1] == pytest.approx(-1.0, abs=0.02)
    assert w.changes[-1]["kind"] == "current"


def test_car_cannot_turn_on_the_spot_and_drives_along_its_heading():
    w = bot(body="car")
    w.bots[0].body.angle = w.bots[0].control.angle = 0.0
    assert w.action_space.names == ("throttle", "steer")
    run(w, [0.0, 1.0], 15)  # full steer at rest: no turn
    assert w.bots[0].body.angle == pytest.approx(0.0, abs=1e-6)
    run(w, [1.0, 0.0], 15)  # 1 s at 6 m/s^2 along +x
    v = w.velocities()[0]
    assert v[0] == pytest.approx(3.0, abs=0.1) and abs(v[1]) < 1e-6
    run(w, [0.5, 1.0], 8)  # turning left while rolling
    assert w.bots[0].body.angle > 0.5
    with pytest.raises(ValueError, match="throttle, steer"):
        w.velocity_to_action(0, [1.0, 0.0])


def test_surface_and_engine_changes_carry_into_a_fresh_arena():
    w = bot()
    assert w.terrain.flat
    w.set_surface("ice")
    w.set_engine(0.6)
    assert not w.terrain.flat and w.terrain.engine == 0.6
    fresh = Arena({"layout": w.layout, "n_bots": 1})
    assert fresh.terrain.spec["surface"] == "ice" and fresh.terrain.engine == 0.6
    w.bots[0].goal = np.array([11.0, 4.0])
    run(w, [1.0, 0.0], 40)  # 2.7 s at 0.6 x 2.4 m/s^2: top speed 0.6 x 4.8 m/s
    assert w.velocities()[0, 0] == pytest.approx(3.0 * 1.6 * 0.6, abs=0.1)
    with pytest.raises(ValueError, match="surface must be one of"):
        w.set_surface("lava")
    with pytest.raises(ValueError, match="engine factor"):
        w.set_engine(0)


@pytest.mark.parametrize(
    "terrain, match",
    [
        ({"surfce": "ice"}, "unknown key"),
        ({"surface": "lava"}, "surface must be one of"),
        ({"hills": [{"center": [1, 1], "radius": -1, "height": 1}]}, "radius must be > 0"),
        ({"currents": [{"rect": [0, 0, 99, 1], "velocity": [1, 0]}]}, "lies outside"),
        ({"patches": [{"rect": [0, 0, 1, 1], "surface": "ice", "x": 1}]}, "unknown key"),
    ],
)
def test_bad_terrain_names_the_field(terrain, match):
    with pytest.raises(ValueError, match=match):
        Arena({"layout": {**OPEN, "terrain": terrain}})


def test_named_terrain_layouts_build_and_bad_options_are_refused():
    for name in ("ice", "slopes", "currents"):
        w = Arena({"layout": name, "n_bots": 2, "body": "car", "terrain_obs": ["slope"]})
        assert w.observe().shape == (2, 4 + 5 + 2)
        assert not w.terrain.flat
    with pytest.raises(ValueError, match="terrain_obs"):
        Arena({"terrain_obs": ["sonar"]})
    with pytest.raises(ValueError, match="body"):
        Arena({"body": "tank"})
    assert math.isfinite(w.lower_bound([1.0, 1.0], [15.0, 11.0]))
