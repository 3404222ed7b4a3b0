"""The lower bound (efficiency, goal timeouts) follows a weakened engine's top speed."""

import pytest

from navbot.worlds.arena import Arena

OPEN = {"name": "t", "size": [12, 8], "boxes": [], "circles": [], "doors": []}


def test_the_lower_bound_uses_the_engine_top_speed_and_not_the_surface():
    w = Arena({"layout": OPEN, "n_bots": 1, "spawn": [[2.0, 4.0]], "goal_min_dist": 1})
    nominal = w.lower_bound([2.0, 4.0], [11.0, 4.0])
    assert nominal == pytest.approx((9.0 - w.config.goal_radius) / w.config.max_speed)
    w.set_surface("ice")  # faster on straights only: the bound stays nominal
    assert w.lower_bound([2.0, 4.0], [11.0, 4.0]) == nominal
    w.set_engine(0.6)
    assert w.lower_bound([2.0, 4.0], [11.0, 4.0]) == pytest.approx(nominal / 0.6)
    w.set_goal(0, [11.0, 4.0])
    assert w.bots[0].timeout == pytest.approx(w.config.timeout_factor * nominal / 0.6)
    fresh = Arena({"layout": w.layout, "n_bots": 1})  # an evaluation arena inherits it
    assert fresh.lower_bound([2.0, 4.0], [11.0, 4.0]) == pytest.approx(nominal / 0.6)
