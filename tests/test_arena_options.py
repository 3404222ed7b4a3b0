"""The hierarchical controller's options: control = "options" (navbot.worlds.arena.options)."""

import numpy as np
import pytest

from navbot.spaces import Discrete
from navbot.worlds.arena import Arena

OPEN = {"name": "t", "size": [12, 8], "boxes": [], "circles": [], "doors": []}
PILLAR = {**OPEN, "circles": [{"name": "p", "center": [6.0, 4.0], "radius": 0.6}]}


def world(layout=OPEN, goal=(11.0, 4.0), **kw):
    cfg = {"layout": layout, "n_bots": 1, "spawn": [[1.0, 4.0]], "route_hint": True,
           "hint_sight": 3.0, "control": "options", **kw}  # fmt: skip
    w = Arena(cfg)
    w.set_goal(0, list(goal))
    return w


def drive(w, option, steps):
    for _ in range(steps):
        w.step(np.array([option]))


def test_options_are_a_discrete_choice_and_option_0_chases_the_waypoint():
    w = world()
    assert w.action_space == Discrete(6)
    a = world()
    drive(w, 0, 20)
    for _ in range(20):  # the chaser's own action through the body's action box
        a.step(np.array([[1.0, 0.0]]))
    assert np.array_equal(w.positions(), a.positions())
    assert w.velocities()[0, 0] == pytest.approx(3.0, abs=0.05)


def test_ease_is_half_speed_and_brake_stops():
    w = world(options=["ease", "brake"])
    drive(w, 0, 30)
    assert w.velocities()[0, 0] == pytest.approx(1.5, abs=0.05)
    drive(w, 1, 10)
    assert np.hypot(*w.velocities()[0]) < 0.05


def test_corner_slows_on_ice_before_a_turn_but_not_on_ground():
    from navbot.worlds.arena.options import option_actions

    wall = {"name": "b", "rect": [3.5, 0.0, 12.0, 5.5]}  # the route turns east above it
    out = {}
    for surface in ("ground", "ice"):
        layout = {**OPEN, "boxes": [wall], "terrain": {"surface": surface}}
        w = world(layout, (10.0, 7.0), options=["chase", "corner"], spawn=[[3.0, 5.0]])
        out[surface] = option_actions(w, np.array([1]))[0]
    assert out["ground"].tolist() == [1.0, 0.0]
    assert 0.5 < out["ice"][0] < 0.95 and out["ice"][1] == 0.0


def test_avoid_pushes_away_from_a_wall_the_chaser_hits():
    from navbot.worlds.arena.options import option_actions

    w = world(PILLAR, (8.0, 4.5), options=["chase", "avoid"], spawn=[[5.0, 4.5]])
    ex, ey = w.frame_basis(0)
    away = w.positions()[0] - np.array([6.0, 4.0])
    chase = option_actions(w, np.array([0]))[0]
    avoid = option_actions(w, np.array([1]))[0]
    v = [a[0] * ex + a[1] * ey for a in (chase, avoid)]
    assert not np.allclose(chase, avoid)
    assert v[1] @ away > v[0] @ away


def test_option_cost_is_charged_for_anything_but_option_0():
    base = world(options=["chase", "ease"])
    cost = world(options=["chase", "ease"], option_cost=0.25)
    for w0, w1, o in ((base, cost, 0), (base, cost, 1)):
        r0 = w0.step(np.array([o]))[1][0]
        r1 = w1.step(np.array([o]))[1][0]
        assert r1 == pytest.approx(r0 - (0.25 if o else 0.0))


def test_a_car_chooses_among_options_too():
    w = world(body="car", options=["chase", "corner", "ease"])
    assert w.action_space == Discrete(3)
    for b in w.bots:
        b.body.angle = b.control.angle = 0.0
    drive(w, 0, 40)
    assert w.positions()[0, 0] > 3.0


def test_bad_options_raise_clear_errors():
    with pytest.raises(ValueError, match="control"):
        world(control="learned")
    with pytest.raises(ValueError, match="route_hint"):
        Arena({"layout": OPEN, "control": "options"})
    with pytest.raises(ValueError, match="options must be a list"):
        world(options=["chase", "fly"])
    with pytest.raises(ValueError, match="options must be a list"):
        world(options=["chase", "chase"])
    with pytest.raises(ValueError, match="option_cost"):
        world(option_cost=-1.0)
    w = world(options=["chase", "ease"])
    with pytest.raises(ValueError, match="option actions"):
        w.step(np.array([2]))
    with pytest.raises(ValueError, match="option actions"):
        w.step(np.array([0.5]))


def test_cached_targets_follow_a_new_goal_and_a_layout_change():
    layout = {**OPEN, "doors": [{"name": "d", "rect": [5.8, 0.0, 6.2, 8.0], "open": True}]}
    w = world(layout, (10.0, 4.0), control="direct", spawn=[[2.0, 4.0]])
    w.observe()  # fills the cache
    w.set_goal(0, [3.0, 7.0])
    assert np.array_equal(w.target_point(0), w.nav.hint_point(np.array([3.0, 7.0]), [2.0, 4.0]))
    w.set_goal(0, [10.0, 4.0])
    before = w.target_point(0)
    w.set_door("d", False)  # the goal is cut off; the waypoint is no longer the open route
    after = w.target_point(0)
    assert np.array_equal(after, w.nav.hint_point(w.bots[0].goal, w.positions()[0]))
    assert not np.array_equal(before, after)


@pytest.mark.parametrize("preset", ["planning", "model-free", "paper"])
def test_an_unseen_state_takes_option_0(preset):
    # the design rests on ties going to the first option (casebase_kernels._argmax)
    from navbot.learners import make_learner

    w = world()
    obs = w.observe()
    L = make_learner("case-based", w.observation_space, w.action_space, {"preset": preset}, 0)
    assert int(L.act(obs[0], explore=False)) == 0
    lo, hi = w.observation_space.low, w.observation_space.high
    far = np.where(obs[0] > (lo + hi) / 2, lo, hi)  # the opposite corner of the box
    L.learn(obs[0], 3, 1.0, obs[0], False)  # option 3 is now better where it was taken
    assert int(L.act(obs[0], explore=False)) == 3
    assert int(L.act(far, explore=False)) == 0


def test_a_held_option_spans_its_control_steps_and_sums_their_rewards():
    kw = {"options": ["chase", "ease"], "option_cost": 0.1}
    held, plain = world(option_hold=3, **kw), world(**kw)
    assert held.decision_dt == pytest.approx(3 * plain.control_dt)
    _, r, *_ = held.step(np.array([1]))
    rs = [plain.step(np.array([1]))[1][0] for _ in range(3)]
    assert held.frame == plain.frame == 3 * plain.config.control_every
    assert np.array_equal(held.positions(), plain.positions())
    assert r[0] == pytest.approx(sum(rs)) and r[0] < 0.5 * 3  # ease: half the progress, less cost


def test_a_goal_that_ends_mid_hold_returns_its_outcome_then_option_0_drives_on():
    kw = {"options": ["chase", "ease"], "goal": (1.6, 4.0)}
    held, plain = world(option_hold=4, **kw), world(**kw)
    for w in (held, plain):
        w.bots[0].body.velocity = (3.0, 0.0)
    _, r, term, trunc, info = held.step(np.array([1]))
    first = plain.step(np.array([1]))
    assert first[2][0] and term[0] and not trunc[0]  # reached in the first control step
    assert r[0] == pytest.approx(first[1][0]) and len(info["events"]) == 1
    for _ in range(3):  # the rest of the hold: option 0 on the next goal, rewarded to nobody
        plain.step(np.array([0]))
    assert np.array_equal(held.positions(), plain.positions())
    with pytest.raises(ValueError, match="option_hold must be an integer >= 1"):
        world(option_hold=0)


@pytest.mark.parametrize("hold", [1, 3])
def test_training_spends_its_minutes_of_game_time_whatever_the_hold(hold, monkeypatch):
    # train_arena budgets decisions by decision_dt: a held step spans `hold` control steps
    import navbot.experiments.arena_train as arena_train

    made = []

    class Recorded(Arena):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            made.append(self)

    monkeypatch.setattr(arena_train, "Arena", Recorded)
    cfg = {"layout": OPEN, "n_bots": 1, "route_hint": True, "hint_sight": 3.0,
           "control": "options", "options": ["chase", "ease"], "option_hold": hold}  # fmt: skip
    run = arena_train.ArenaRun(
        world=cfg,
        learner_config={"tau_s": 0.6},
        minutes=0.05,
        eval_every=0.05,
        eval_goals=2,
        eval_bots=1,
        traces=False,
    )
    arena_train.train_arena(run, seed=0)
    trained = made[0]  # the training world (evaluations build their own)
    assert trained.frame * trained.dt == pytest.approx(0.05 * 60, abs=trained.decision_dt)


def test_a_hold_needs_options_and_a_bound():
    with pytest.raises(ValueError, match="option_hold 2 needs control = 'options'"):
        Arena({"layout": OPEN, "option_hold": 2})
    with pytest.raises(ValueError, match="option_hold must be <= 100"):
        world(option_hold=101)
