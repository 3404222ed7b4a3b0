"""The arena world: sensors, goals, determinism, bad layouts, changes, baseline, view."""

import math
from pathlib import Path

import numpy as np
import pytest

from navbot.worlds import make_world
from navbot.worlds.arena import Arena
from navbot.worlds.arena_layouts import check_layout, clearance, get_layout

OPEN_LAYOUT = {"name": "t", "size": [10, 8], "boxes": [], "circles": [], "doors": []}


def one_bot(layout=None, spawn=(2.0, 4.0), **kw):
    return Arena({"layout": layout or OPEN_LAYOUT, "n_bots": 1, "spawn": [list(spawn)], **kw})


def test_registered_and_spaces():
    w = make_world("arena", layout="open", n_bots=2)
    obs = w.observe()
    assert obs.shape == (2, 8) and w.observation_space.dim == 8
    assert all(w.observation_space.contains(o) for o in obs)
    assert w.action_space.dim == 2


def test_ray_toward_wall_reads_known_distance():
    w = one_bot(spawn=(2.0, 4.0))
    c = w.config
    # West to the boundary (a segment of radius 0.05 at x = 0): centre distance 1.95.
    reading = w.rays(np.array([2.0, 4.0]), np.array([-1.0, 0.0]))
    front = int(np.argmin(np.abs(w.ray_angles)))
    assert reading[front] == pytest.approx((1.95 - c.bot_radius) / c.ray_range, abs=1e-6)
    # East: nothing within range.
    assert w.rays(np.array([2.0, 4.0]), np.array([1.0, 0.0]))[front] == 1.0


def test_ray_sees_a_pillar_and_its_move():
    layout = {**OPEN_LAYOUT, "circles": [{"name": "p", "center": [5.0, 4.0], "radius": 0.5}]}
    w = one_bot(layout, spawn=(3.0, 4.0))
    front = int(np.argmin(np.abs(w.ray_angles)))
    r = w.rays(np.array([3.0, 4.0]), np.array([1.0, 0.0]))[front]
    assert r == pytest.approx((1.5 - w.config.bot_radius) / w.config.ray_range, abs=1e-6)
    w.move_obstacle("p", [5.0, 6.5])
    assert w.rays(np.array([3.0, 4.0]), np.array([1.0, 0.0]))[front] == 1.0


def test_reaching_a_goal_terminates_and_a_new_goal_appears():
    w = one_bot(spawn=(2.0, 4.0))
    w.set_goal(0, [4.0, 4.0])
    first = w.bots[0].goal_id
    for _ in range(60):
        obs, r, term, trunc, info = w.step(np.array([[1.0, 0.0]]))
        if term[0]:
            break
    assert term[0] and not trunc[0]
    assert info["events"][0]["reached"] and info["events"][0]["goal_id"] == first
    assert w.bots[0].goal_id != first
    assert np.hypot(*(w.bots[0].goal - w.positions()[0])) >= w.config.goal_min_dist - 1e-9
    assert info["events"][0]["time"] >= info["events"][0]["lower_bound"]


def test_timeout_truncates_and_moves_the_goal():
    w = one_bot(spawn=(2.0, 4.0))
    w.set_goal(0, [8.0, 4.0])
    old = w.bots[0].goal.copy()
    limit = w.bots[0].timeout
    assert limit == pytest.approx(3.0 * (6.0 - w.config.goal_radius) / w.config.max_speed)
    for _ in range(1000):
        obs, r, term, trunc, info = w.step(np.zeros((1, 2)))
        if trunc[0]:
            break
    assert trunc[0] and not term[0]
    assert w.time == pytest.approx(limit, abs=2 * w.control_dt)
    assert not np.allclose(w.bots[0].goal, old)
    assert info["final_obs"][0, 0] == pytest.approx(1.0)  # the old goal, 6 m away
    assert not info["events"][0]["reached"]


def test_same_seed_same_run_different_seed_different_run():
    def run(seed):
        w = Arena({"layout": "pillars", "n_bots": 3}, seed=seed)
        rng = np.random.default_rng(0)
        out = [w.observe()]
        for _ in range(80):
            out.append(w.step(rng.uniform(-1, 1, (3, 2)))[0])
        return np.array(out), w.goals()

    a, ga = run(5)
    b, gb = run(5)
    c, _ = run(6)
    assert np.array_equal(a, b) and np.array_equal(ga, gb)
    assert not np.array_equal(a, c)


def test_reset_rebuilds_the_original_layout():
    w = Arena({"layout": "rooms"}, seed=1)
    w.set_door("door_south", False)
    assert not w._item("doors", "door_south")["open"]
    w.reset()
    assert w._item("doors", "door_south")["open"]


def test_bad_layouts_and_goals_raise_clear_errors():
    with pytest.raises(ValueError, match="overlaps an obstacle"):
        Arena({"layout": "pillars", "spawn": [[3.0, 2.5]]})
    w = Arena({"layout": "pillars"}, seed=0)
    with pytest.raises(ValueError, match="inside or too close to an obstacle"):
        w.set_goal(0, [3.0, 2.5])
    with pytest.raises(ValueError, match="outside"):
        w.set_goal(0, [30.0, 2.5])
    with pytest.raises(ValueError, match="unknown key"):
        check_layout({**OPEN_LAYOUT, "walls": []})
    with pytest.raises(ValueError, match="outside the 10.0 x 8.0 arena"):
        check_layout({**OPEN_LAYOUT, "circles": [{"center": [9.8, 4], "radius": 0.5}]})
    with pytest.raises(ValueError, match="two shapes named"):
        check_layout({**OPEN_LAYOUT, "boxes": [{"name": "a", "rect": [1, 1, 2, 2]}] * 2})
    with pytest.raises(ValueError, match="unknown arena layout"):
        get_layout("maze")
    with pytest.raises(ValueError, match="n_bots"):
        Arena({"n_bots": 0})
    with pytest.raises(ValueError, match="actions must have shape"):
        w.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        w.step(np.array([[np.nan, 0.0]]))


def test_closing_a_door_lengthens_the_route_and_blocks_rays():
    w = Arena({"layout": "rooms"}, seed=0)
    a, b = np.array([6.0, 3.0]), np.array([10.0, 3.0])  # either side of door_south
    before = w.lower_bound(a, b)
    w.set_door("door_south", False)
    after = w.lower_bound(a, b)
    assert before == pytest.approx((4.0 - w.config.goal_radius) / w.config.max_speed, rel=0.02)
    assert after > 2 * before
    assert clearance(w.layout, np.array([[8.0, 3.0]]))[0] == 0.0
    front = int(np.argmin(np.abs(w.ray_angles)))
    assert w.rays(a, np.array([1.0, 0.0]))[front] < 1.0


def test_action_frame_round_trip_and_speed_limit():
    w = Arena({"layout": "open", "n_bots": 1}, seed=3)
    v = np.array([1.2, -2.0])
    assert np.allclose(w.action_to_velocity(0, w.velocity_to_action(0, v)), v)
    fast = w.action_to_velocity(0, [1.0, 1.0])
    assert np.hypot(*fast) == pytest.approx(w.config.max_speed)
    w.step(np.array([[1.0, 1.0]]))
    for _ in range(20):
        w.step(np.array([[1.0, 1.0]]))
        assert np.hypot(*w.velocities()[0]) <= w.config.max_speed * 1.001


def test_astar_steering_reaches_goals_without_collisions():
    from navbot.planning.steering import AStarSteering

    w = Arena({"layout": "rooms", "n_bots": 2}, seed=2)
    ctl = AStarSteering(w)
    for _ in range(300):
        w.step(ctl.actions())
    assert len(w.records) >= 4
    assert all(r["reached"] for r in w.records)
    assert np.median([r["time"] / r["lower_bound"] for r in w.records]) < 1.4


def test_route_hint_leads_through_a_door_where_straight_fails():
    def drive(hint: bool):
        w = Arena({"layout": "rooms", "route_hint": hint, "spawn": [[6.5, 2.0]]}, seed=0)
        w.set_goal(0, [6.5, 10.0])  # north-west room; the straight line hits the wall
        for _ in range(400):
            _, _, term, trunc, _ = w.step(np.array([[1.0, 0.0]]))
            if term[0] or trunc[0]:
                return bool(term[0])
        return False

    assert drive(True)
    assert not drive(False)


def test_follow_goal_tracks_the_player():
    w = Arena({"layout": "open", "goal_mode": "follow", "player": True}, seed=0)
    w.set_player_velocity([1.0, 0.0])
    for _ in range(10):
        w.step(np.zeros((1, 2)))
    assert np.allclose(w.bots[0].goal, np.array(w.player_body.position), atol=0.2)
    assert math.isinf(w.bots[0].timeout)


@pytest.mark.slow
def test_training_is_deterministic_and_beats_random_quickly():
    from navbot.experiments.arena import ArenaRun, train_arena

    run = ArenaRun(
        world={"layout": "open"},
        learner_config={"tau_s": 0.6, "delta_s": 0.3, "sigma_s": 0.3, "gamma": 0.9},
        minutes=0.6,
        eval_every=0.6,
        eval_goals=6,
        eval_bots=6,
    )
    a = train_arena(run, seed=1)
    b = train_arena(run, seed=1)
    assert a["rows"] == b["rows"]
    assert a["rows"][-1]["success"] > a["baselines"]["before"]["random"]["success"]
    assert a["baselines"]["before"]["astar"]["success"] == 1.0


def test_view_renders_headless_frames(tmp_path: Path):
    from navbot.render.arena_view import ArenaView

    w = Arena({"layout": "rooms", "n_bots": 2, "route_hint": True}, seed=0)
    v = ArenaView(w, render_mode="rgb_array", scale=20)
    w.step(np.ones((2, 2)))
    frame = v.render()
    assert frame.shape == (12 * 20 + v.hud, 16 * 20, 3) and frame.dtype == np.uint8
    assert frame.std() > 0
    v.save_png(tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 0
    assert np.allclose(v.to_world(v._pts([[3.0, 4.0]])[0]), [3.0, 4.0], atol=0.05)


@pytest.mark.parametrize("name", ["pillars", "rooms", "change", "team", "pillars-route"])
def test_arena_scenarios_parse(name):
    from navbot.experiments.scenario import load_scenario

    path = Path(__file__).parent.parent / "scenarios" / f"arena-{name}.toml"
    full = load_scenario(path)
    quick = load_scenario(path, quick=True)
    assert full.kind == "arena" and len(full.spec["seeds"]) == 10
    assert quick.expect and quick.spec["minutes"] < full.spec["minutes"]


def test_a_goal_covered_by_a_moved_pillar_moves_on():
    layout = {**OPEN_LAYOUT, "circles": [{"name": "p", "center": [8.5, 6.5], "radius": 0.5}]}
    w = one_bot(layout, spawn=(2.0, 2.0), route_hint=True)
    w.set_goal(0, [5.0, 4.0])
    w.move_obstacle("p", [5.0, 4.0])
    obs, r, term, trunc, info = w.step(np.zeros((1, 2)))
    assert trunc[0] and not info["events"][0]["reached"]
    assert clearance(w.layout, w.bots[0].goal[None])[0] > w.config.bot_radius


def test_hint_sight_waypoint_is_farther_along_the_route_and_in_sight():
    from navbot.planning.astar import line_of_sight

    start, goal = [1.0, 6.0], [15.0, 6.0]  # the row of pillars lies between them
    far = Arena({"layout": "pillars", "route_hint": True, "hint_sight": 4.0, "spawn": [start]})
    far.set_goal(0, goal)
    p = np.array(start)
    b = far.hint_point(0)
    far.config.hint_sight = 0.0  # the same bot and route, the descent hint
    a = far.hint_point(0)
    far.config.hint_sight = 4.0
    # the descent hint is 4 cells ahead (1-1.4 m, from the cell centre); the taut one is
    # farther (a pillar at (4.75, 6) hides the rest of the route) but still in sight
    assert np.hypot(*(a - p)) < 1.7
    assert 2.5 < np.hypot(*(b - p)) <= 4.0 + 0.5
    assert line_of_sight(far.grid, far.grid.centre(far.grid.cell_of(p)), b)
    assert far.geodesic(goal, b) < far.geodesic(goal, a)  # nearer the goal along the route
    # a goal in plain sight within range is the waypoint itself
    far.set_goal(0, [3.0, 6.0])
    assert np.allclose(far.hint_point(0), [3.0, 6.0])
    with pytest.raises(ValueError, match="hint_sight"):
        Arena({"layout": "pillars", "hint_sight": -1.0})
