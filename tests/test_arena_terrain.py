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
        extra_obs=["slope", "ahead", "grip"],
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
        w = Arena({"layout": name, "n_bots": 2, "body": "car", "extra_obs": ["slope"]})
        assert w.observe().shape == (2, 4 + 5 + 2)
        assert not w.terrain.flat
    with pytest.raises(ValueError, match="extra_obs"):
        Arena({"extra_obs": ["sonar"]})
    with pytest.raises(ValueError, match="body"):
        Arena({"body": "tank"})
    assert math.isfinite(w.lower_bound([1.0, 1.0], [15.0, 11.0]))


def test_goal_metrics_mean_time_counts_a_miss_at_its_give_up_time():
    from navbot.experiments.arena import goal_metrics

    recs = [
        {"time": 2.0, "lower_bound": 1.0, "reached": True, "collisions": 0},
        {"time": 6.0, "lower_bound": 2.0, "reached": False, "collisions": 1},
    ]
    m = goal_metrics(recs)
    assert m["mean_time"] == pytest.approx(4.0) and m["success"] == 0.5
    assert m["efficiency"] == pytest.approx(2.0)


def test_tune_prefers_success_then_time_and_keeps_the_first_tie():
    from navbot.planning.tuning import tune

    scores = {1: (0.9, 3.0), 2: (1.0, 5.0), 3: (1.0, 4.0), 4: (1.0, 4.0)}
    best, m, table = tune(
        lambda g: {"success": scores[g["k"]][0], "mean_time": scores[g["k"]][1]},
        [{"k": k} for k in scores],
    )
    assert best == {"k": 3} and m["mean_time"] == 4.0 and len(table) == 4
    with pytest.raises(ValueError, match="empty"):
        tune(lambda g: {}, [])


def test_evaluate_traces_start_at_each_pair_and_the_car_baseline_reaches_goals():
    from navbot.experiments.arena import eval_pairs, evaluate

    cfg = {"layout": "pillars", "body": "car", "route_hint": True}
    w = Arena(cfg, seed=0)
    pairs = eval_pairs(w, 3, seed=1)
    m = evaluate(cfg, w.layout, pairs, "astar", n_bots=3, trace=True)
    assert m["goals"] == 3 and m["success"] > 0.5
    for tr, (s, g) in zip(m["traces"], pairs):
        assert tr["start"] == s.tolist() and tr["goal"] == g.tolist()
        end = np.array(tr["path"][-1])
        assert not tr["reached"] or np.hypot(*(end - g)) < 1.5


def test_terrain_change_run_reports_recovery_on_the_same_pairs():
    from navbot.experiments.arena import ArenaRun, train_arena

    run = ArenaRun(
        world={"layout": "pillars", "route_hint": True, "extra_obs": ["grip"]},
        learner_config={"tau_s": 0.6, "delta_s": 0.3, "sigma_s": 0.3, "action_bins": 3},
        minutes=0.3,
        eval_every=0.15,
        eval_goals=3,
        eval_bots=3,
        change={"at_minutes": 0.15, "kind": "surface", "surface": "ice"},
        after_every=0.05,
        baselines=False,
    )
    res = train_arena(run, seed=0)
    s = res["summary"]
    assert "recovery_goals_level" in s and s["final_mean_time"] > 0
    assert res["traces"]["layout"]["terrain"]["surface"] == "ice"
    assert len(res["traces"]["learner"]) == 3 and len(res["traces"]["astar"]) == 3
    assert len(res["rows"]) == 6  # 0, 0.15 (just before the change), + 1 step, 0.2, 0.25, 0.3


def test_baselines_include_the_retuned_steering_and_its_gains():
    from navbot.experiments.arena_eval import eval_pairs
    from navbot.experiments.arena_train import ArenaRun, _baselines

    run = ArenaRun(world={"layout": "ice", "route_hint": True}, eval_bots=2, tuned_baseline=True)
    w = Arena(run.world, seed=0)
    b = _baselines(run, w.layout, eval_pairs(w, 2, seed=0), seed=0)
    assert set(b) == {"astar", "straight", "random", "astar_tuned"}
    tuned = b["astar_tuned"]
    assert set(tuned["gains"]) == {"speed", "corner_slow"}
    assert (tuned["success"], -tuned["mean_time"]) >= (
        b["astar"]["success"],
        -b["astar"]["mean_time"],
    )


@pytest.mark.parametrize(
    "change, match",
    [
        ({"at_minutes": 1, "kind": "quake"}, "kind must be one of"),
        ({"at_minutes": 1, "kind": "surface"}, "needs surface"),
        ({"at_minutes": 1, "kind": "engine", "factor": "half"}, "needs factor"),
        ({"at_minutes": 1, "kind": "current"}, "name must be a string"),
    ],
)
def test_bad_terrain_changes_are_refused(change, match):
    from navbot.experiments.arena import ArenaRun

    with pytest.raises(ValueError, match=match):
        ArenaRun(change=change)


def test_view_draws_terrain_cars_and_waypoints(tmp_path):
    from navbot.render.arena_view import ArenaView

    w = Arena({"layout": "slopes", "n_bots": 2, "body": "car", "route_hint": True})
    v = ArenaView(w, render_mode="rgb_array", scale=10)
    frame = v.render()
    assert frame.shape == (w.height * 10 + v.hud, w.width * 10, 3)
    hill = v._pts([4.5, 3.5])[0].astype(int)  # a hill's top is shaded, not white
    assert tuple(frame[hill[1], hill[0]]) != (255, 255, 255)
    w.set_surface("ice")
    ice = v.render()
    corner = v._pts([0.5, 11.5])[0].astype(int)
    assert tuple(ice[corner[1], corner[0]]) != tuple(frame[corner[1], corner[0]])
    v.close()
