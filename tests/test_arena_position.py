"""The opt-in world-frame inputs ``position`` and ``goal`` (issue 11's door row)."""

import numpy as np
import pytest

from navbot.worlds.arena import Arena


def rooms(spawn, goal, extra):
    w = Arena({"layout": "rooms", "n_bots": 1, "spawn": [list(spawn)], "extra_obs": extra})
    w.set_goal(0, list(goal))
    return w


def test_position_and_goal_tell_apart_places_the_egocentric_inputs_alias():
    # the rooms layout turned half round its centre: the same view in two other rooms
    a = rooms((6.0, 3.0), (10.0, 3.0), ["position", "goal"])
    b = rooms((10.0, 9.0), (6.0, 9.0), ["position", "goal"])
    names = a.observation_space.names
    assert names[-4:] == ("position_x", "position_y", "goal_x", "goal_y")
    oa, ob = a.observe()[0], b.observe()[0]
    np.testing.assert_allclose(oa[:-4], ob[:-4], atol=1e-9)
    np.testing.assert_allclose(oa[-4:], [-0.25, -0.5, 0.25, -0.5])
    np.testing.assert_allclose(ob[-4:], [0.25, 0.5, -0.25, 0.5])
    assert a.observation_space.contains(oa)


def test_the_default_inputs_are_unchanged_and_a_channel_only_once():
    plain = rooms((6.0, 3.0), (10.0, 3.0), [])
    more = rooms((6.0, 3.0), (10.0, 3.0), ["goal"])
    assert more.observation_space.dim == plain.observation_space.dim + 2
    np.testing.assert_array_equal(more.observe()[0][:-2], plain.observe()[0])
    with pytest.raises(ValueError, match="extra_obs"):
        Arena({"layout": "rooms", "extra_obs": ["position", "position"]})
