"""The shield under the options and the arrive option (navbot.worlds.arena.options)."""

import numpy as np
import pytest

from navbot.worlds.arena import Arena
from navbot.worlds.arena.options import _contact_margin, option_actions

# a wall across the way on ice: the route turns over its top, so a bot coming fast along
# +x at the wall's height overshoots into it unless it brakes in time
WALL = {"name": "t", "size": [12, 8], "boxes": [{"name": "b", "rect": [7.0, 0.0, 8.0, 6.0]}],
        "circles": [], "doors": [], "terrain": {"surface": "ice"}}  # fmt: skip


def world(shield, layout=WALL, spawn=(2.0, 3.0), goal=(10.0, 2.0), v=(3.0, 0.0), **kw):
    cfg = {"layout": layout, "n_bots": 1, "spawn": [list(spawn)], "route_hint": True,
           "hint_sight": 3.0, "control": "options", "shield": shield,
           "options": ["chase", "arrive"], **kw}  # fmt: skip
    w = Arena(cfg)
    w.set_goal(0, list(goal))
    w.bots[0].body.velocity = v
    return w


def contact_margin(w, pos, vel):
    """The shield's margin and velocity at the braking the grip under ``pos`` allows."""
    b = w.terrain.braking(w.terrain.surface_at(pos)[0], w.config.max_accel)
    return _contact_margin(w, pos, vel, b)


def contacts(w, option, steps=60):
    n = 0
    for _ in range(steps):
        w.step(np.array([option]))
        n += w.bots[0].contacts
    return n


@pytest.mark.parametrize("option", [0, 1])
def test_the_shield_stops_the_overshoot_into_the_wall_and_counts_its_overrides(option):
    assert contacts(world(False), option) > 0
    w = world(True)
    assert contacts(w, option) == 0
    over, decisions = w.shield_stats.tolist()
    assert decisions == 60 and 0 < over < 60


def test_the_shield_leaves_a_bot_alone_when_nothing_is_ahead():
    open_ice = {**WALL, "boxes": []}
    w = world(True, open_ice, goal=(10.0, 3.0))
    a = option_actions(w, np.array([0]))
    assert a.tolist() == [[1.0, 0.0]] and w.shield_stats.tolist() == [0, 1]
    margin, safe = contact_margin(w, w.positions(), w.velocities())
    assert margin[0] == np.inf and safe[0].tolist() == [3.0, 0.0]


def test_the_shields_velocity_keeps_the_slide_along_the_wall_and_drops_the_speed_into_it():
    open_ice = {**WALL, "boxes": []}
    w = world(True, open_ice, spawn=(6.0, 7.3), goal=(10.0, 7.3))
    vel = np.array([[3.0, 1.0]])  # 1 m/s toward the top wall, 0.3 m of gap: too late to stop
    margin, safe = contact_margin(w, w.positions(), vel)
    assert margin[0] < 0
    assert safe[0] == pytest.approx([3.0, 0.0])
    far = np.array([[3.0, 0.1]])  # 0.1 m/s toward it: room to stop
    assert contact_margin(w, w.positions(), far)[0][0] > 0


def test_arrive_is_the_chaser_on_ground_far_out_and_slower_on_ice_near_the_waypoint():
    ground = {**WALL, "boxes": [], "terrain": {"surface": "ground"}}
    w = world(False, ground, goal=(10.0, 3.0), v=(0.0, 0.0))
    assert option_actions(w, np.array([1])).tolist() == option_actions(w, np.array([0])).tolist()
    ice = world(False, {**WALL, "boxes": []}, spawn=(9.0, 3.0), goal=(10.0, 3.0), v=(0.0, 0.0))
    v = option_actions(ice, np.array([1]))[0]
    # able to stop within the 1 m left at ice's grip (12 * 0.2 m/s^2), of 1.6 x 3 m/s
    assert v[0] == pytest.approx(np.sqrt(2 * 2.4 * 1.0) / 4.8) and v[1] == 0.0


def test_a_bad_shield_setting_is_refused():
    with pytest.raises(ValueError, match="shield must be true or false"):
        world("yes")
    with pytest.raises(ValueError, match="shield needs control = 'options'"):
        Arena({"layout": WALL, "shield": True})
    with pytest.raises(ValueError, match="body 'car'"):
        world(True, body="car")
    with pytest.raises(ValueError, match="shield_margin must be a finite number >= 0"):
        world(True, shield_margin=-1.0)


def test_the_default_options_are_the_six_without_arrive():
    w = Arena({"layout": WALL, "route_hint": True, "control": "options"})
    assert w.config.options == ["chase", "corner", "ease", "hold", "brake", "avoid"]


def test_fixed_policies_share_the_pairs_and_report_the_shielded_share():
    from navbot.experiments.arena_fixed import fixed_policies

    cfg = {"layout": "ice", "n_bots": 2, "route_hint": True, "hint_sight": 3.0,
           "control": "options", "options": ["arrive", "chase"]}  # fmt: skip
    res = fixed_policies(cfg, ["arrive", "arrive+shield"], [0], eval_goals=3, eval_bots=3)
    plain, shielded = res["arrive"][0], res["arrive+shield"][0]
    assert plain["shielded"] is None and 0 <= shielded["shielded"] < 1
    assert plain["success"] is not None and plain["seed"] == 0
    with pytest.raises(ValueError, match="not one of the world's options"):
        fixed_policies(cfg, ["ease"], [0], eval_goals=3, eval_bots=3)


def test_rush_is_arrive_planned_at_twice_the_grip():
    ice = world(False, {**WALL, "boxes": []}, spawn=(9.0, 3.0), goal=(10.0, 3.0), v=(0.0, 0.0),
                options=["arrive", "rush"])  # fmt: skip
    arrive, rush = option_actions(ice, np.array([0]))[0], option_actions(ice, np.array([1]))[0]
    assert rush[0] == pytest.approx(np.sqrt(2) * arrive[0]) and rush[1] == 0.0


def test_the_stop_and_waypoint_inputs_and_the_speed_scale():
    kw = {"extra_obs": ["waypoint", "stop"], "distance_scale": 4.0}
    open_ice = {**WALL, "boxes": []}
    w = world(False, open_ice, spawn=(8.0, 3.0), goal=(10.0, 3.0), v=(4.0, 0.0), **kw)
    obs = w.observe()[0]
    names = w.observation_space.names
    # 2 m to the waypoint (the goal); 4 m/s needs 16 / (2 * 2.4) = 3.33 m to stop on ice
    assert obs[names.index("waypoint")] == pytest.approx(2.0 / 4.0)
    assert obs[names.index("stop")] == pytest.approx((2.0 - 16 / 4.8) / 4.0)
    assert obs[names.index("v_x")] == 1.0  # 4 m/s reads past the 3 m/s top: clipped
    fast = world(False, open_ice, spawn=(8.0, 3.0), goal=(10.0, 3.0), v=(4.0, 0.0),
                 speed_scale=4.8, **kw)  # fmt: skip
    assert fast.observe()[0][names.index("v_x")] == pytest.approx(4.0 / 4.8)
    with pytest.raises(ValueError, match="speed_scale"):
        world(False, speed_scale=-1.0)


def test_arena_fixed_drives_the_runs_own_pairs_and_evaluation_arena():
    from navbot.experiments.arena_fixed import fixed_policies
    from navbot.experiments.arena_train import ArenaRun, train_arena

    cfg = {"layout": "ice", "n_bots": 2, "route_hint": True, "hint_sight": 3.0,
           "control": "options", "options": ["arrive", "chase"], "shield": True}  # fmt: skip
    lc = {"tau_s": 0.6, "delta_s": 0.3, "sigma_s": 0.3}
    run = ArenaRun(world=cfg, learner_config=lc, minutes=0.02, eval_every=0.02, eval_goals=3,
                   eval_bots=3, traces=False)  # fmt: skip
    first = train_arena(run, seed=3)["rows"][0]  # before any training: option 0 everywhere
    fixed = fixed_policies(cfg, ["arrive+shield", "astar"], [3], eval_goals=3, eval_bots=3)
    assert first["mean_time"] == fixed["arrive+shield"][0]["mean_time"]
    assert first["shielded"] == fixed["arrive+shield"][0]["shielded"]
    assert first["astar_mean_time"] == fixed["astar"][0]["mean_time"]
    assert first["astar_collisions_per_min"] == fixed["astar"][0]["collisions_per_min"]


def test_arena_fixed_reads_the_scenario_through_the_loader(tmp_path, capsys):
    from navbot.experiments.arena_fixed import main

    text = """kind = "arena"
eval_goals = 2
eval_bots = 2
[world]
layout = "ice"
route_hint = true
control = "options"
options = ["arrive", "chase"]
[learners.a]
learner = "case-based"
[learners.b]
learner = "case-based"
world = { options = ["chase", "ease"] }
"""
    good = tmp_path / "s.toml"
    good.write_text(text)
    assert main([str(good), "--seeds", "1", "--policies", "ease", "--label", "b"]) == 0
    assert "(b), 1 seeds" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="not one of the world's options"):
        main([str(good), "--seeds", "1", "--policies", "ease"])  # label a has no ease
    with pytest.raises(SystemExit, match="not a learner label"):
        main([str(good), "--seeds", "1", "--label", "c"])
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("route_hint = true", "route_hnit = true"))
    with pytest.raises(SystemExit, match="route_hnit"):
        main([str(bad), "--seeds", "1"])
