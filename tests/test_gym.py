"""Gymnasium interoperability: navbot envs pass check_env; NavBrain runs on Gymnasium envs."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium import spaces  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import navbot.gym as ngym  # noqa: E402
from navbot.gym_brain import (  # noqa: E402
    GymBrain,
    estimate_bounds,
    evaluate_returns,
    navbot_spaces,
    train_gym,
)

TABULAR = {"learner": "tabular", "learner_config": {"bins": 20}}


# -- navbot worlds as Gymnasium envs ---------------------------------------------------------
@pytest.mark.parametrize("env_id", ngym.registered_ids())
def test_check_env_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id)
        check_env(env.unwrapped)  # also makes the env in every declared render mode
        env.close()


def test_registered_ids_cover_the_mountain_cars():
    ids = ngym.registered_ids()
    assert "navbot/MountainCar-v0" in ids and "navbot/MountainCarContinuous-v0" in ids
    for eid in ids:
        spec = gym.spec(eid)
        assert spec.max_episode_steps == ngym.ENV_IDS[eid][3]
        assert "rgb_array" in gym.make(eid).metadata["render_modes"]


def test_module_id_form_and_reset_state_and_dtypes():
    env = gym.make("navbot.gym:navbot/MountainCar-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=3, options={"state": (-0.5, 0.01)})
    assert obs.dtype == np.float32 and np.allclose(obs, [-0.5, 0.01])
    obs2, r, term, trunc, _ = env.step(2)
    assert r == -1.0 and not term and not trunc
    assert obs2[1] > obs[1] - 0.0025  # pushed right
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3  # something is drawn
    # the live world is reachable, e.g. to reverse the engine
    env.unwrapped.world.amplitude = -1.0
    env.reset(options={"state": (-0.5, 0.0)})
    assert env.step(2)[0][1] < 0.0


def test_time_limit_and_seeded_starts():
    a, b = gym.make("navbot/MountainCar-v0"), gym.make("navbot/MountainCar-v0")
    oa, ob = a.reset(seed=11)[0], b.reset(seed=11)[0]
    assert np.array_equal(oa, ob)
    assert not np.array_equal(oa, a.reset(seed=12)[0])
    a.reset(options={"state": (-1.2, 0.0)})
    steps, done = 0, False
    while not done:
        _, _, term, trunc, _ = a.step(1)  # engine off from the left wall: never at the goal
        steps += 1
        done = term or trunc
    assert trunc and steps == 200


def test_bad_render_mode_is_refused():
    with pytest.raises(ValueError, match="render_mode 'human'"):
        ngym.WorldEnv(render_mode="human")


# -- NavBrain from Gymnasium spaces ------------------------------------------------------------
def _roll(env_id, seed, n, config, **make_kw):
    env = gym.make(env_id, **make_kw)
    brain = GymBrain.for_env(env, config=config, seed=seed)
    obs, _ = env.reset(seed=seed)
    actions = []
    for _ in range(n):
        a = brain.act(obs)
        assert env.action_space.contains(a), a
        actions.append(np.asarray(a).tolist())
        obs, r, term, trunc, _ = env.step(a)
        brain.reward(r, terminal=term, truncated=trunc, next_obs=obs)
        if term or trunc:
            obs, _ = env.reset()
    return brain, actions


@pytest.mark.parametrize(
    "env_id,kwargs",
    [("MountainCar-v0", {}), ("MountainCarContinuous-v0", {}), ("Pendulum-v1", {})],
)
def test_round_trip_each_action_kind(env_id, kwargs):
    brain, actions = _roll(env_id, 5, 450, None, **kwargs)
    _, again = _roll(env_id, 5, 450, None, **kwargs)
    assert actions == again  # same seed, same actions
    st = brain.stats()
    assert st["ticks"] == 450 and st["transitions"] >= 440
    greedy = brain.greedy_batch(np.zeros((4, brain.observation_box.dim), dtype=np.float32))
    env = gym.make(env_id)
    assert all(env.action_space.contains(a) for a in greedy)
    if isinstance(env.action_space, spaces.Box):
        assert greedy.dtype == env.action_space.dtype


def test_for_env_applies_the_env_preset():
    from navbot.gym_brain import PRESETS

    brain = GymBrain.for_env(gym.make("MountainCarContinuous-v0"))
    cfg = brain.brain.learner.config
    for key, value in PRESETS["MountainCarContinuous-v0"].items():
        assert getattr(cfg, key) == value


def test_truncation_bootstraps_from_the_final_observation():
    env = gym.make("MountainCar-v0", max_episode_steps=5)
    brain = GymBrain.for_env(env, config=TABULAR, seed=0)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, r, term, trunc, _ = env.step(brain.act(obs))
        brain.reward(r, terminal=term, truncated=trunc, next_obs=obs)
    st = brain.stats()
    assert trunc and st["truncations"] == 1 and st["dropped"] == 0 and st["transitions"] == 5


def test_discrete_start_offset_and_save_load(tmp_path):
    obs_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    brain = GymBrain(obs_space, spaces.Discrete(3, start=-1), TABULAR, seed=1)
    acts = {brain.act(np.array([0.1, 0.2], np.float32)) for _ in range(50)}
    brain.reward(0.0)
    assert acts <= {-1, 0, 1}
    brain.brain.save(tmp_path / "b.npz")
    from navbot.brain import NavBrain

    loaded = NavBrain.load(tmp_path / "b.npz")
    x = np.array([0.3, -0.4])
    assert [brain.brain.act(x) for _ in range(20)] == [loaded.act(x) for _ in range(20)]


def test_unsupported_spaces_say_what_would_work():
    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    d3 = spaces.Discrete(3)
    cases = [
        (spaces.Dict({"a": box}), d3, "FlattenObservation"),
        (spaces.Tuple((box, box)), d3, "FlattenObservation"),
        (spaces.Discrete(5), d3, "tabular"),
        (spaces.Box(0, 255, (64, 64, 3), np.uint8), d3, "image"),
        (spaces.Box(-1.0, 1.0, (40,), np.float32), d3, "too large"),
        (box, spaces.MultiDiscrete([2, 3]), "one Discrete"),
        (box, spaces.Tuple((d3, d3)), "Discrete or a 1-D bounded Box"),
        (box, spaces.Box(-np.inf, np.inf, (1,), np.float32), "RescaleAction"),
        (box, spaces.Box(-1.0, 1.0, (2, 2), np.float32), "1-D Box action"),
    ]
    for ob, ac, words in cases:
        with pytest.raises(ValueError, match=words):
            navbot_spaces(ob, ac)


def test_unbounded_observations_need_bounds():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match=r"dimension\(s\) \[1, 3\].*obs_bounds"):
        GymBrain.for_env(env)
    box, _ = navbot_spaces(
        env.observation_space, env.action_space, ([None, -3.0, None, -4.0], [None, 3, None, 4])
    )
    assert box.low[1] == -3.0 and box.high[3] == 4.0
    assert box.high[0] == pytest.approx(4.8)  # the env's own bound is kept
    with pytest.raises(ValueError, match="obs_bounds low must have 4 entries"):
        navbot_spaces(env.observation_space, env.action_space, ([0.0], [1.0]))
    with pytest.raises(ValueError, match="unknown key"):
        navbot_spaces(env.observation_space, env.action_space, {"lo": 1})
    lo, hi = estimate_bounds(env, steps=300, seed=0)
    assert np.all(np.isfinite(lo)) and np.all(hi > lo)
    assert lo[0] == pytest.approx(-4.8) and hi[2] == pytest.approx(0.41887903)
    brain = GymBrain.for_env(env, config=TABULAR, obs_bounds=(lo, hi))
    brain.act(np.array([0.0, 100.0, 0.0, 0.0], np.float32))  # far outside: clipped
    assert brain.stats()["clipped"] == 1


def test_evaluation_is_seeded_and_counts_returns():
    pol = lambda obs: np.full(len(obs), 1, dtype=np.int64)  # noqa: E731
    r1 = evaluate_returns(lambda: gym.make("MountainCar-v0"), pol, 7, seed=4, n_envs=3)
    assert r1.shape == (7,) and np.all(r1 == -200.0)  # engine off never reaches the goal
    bad = lambda obs: np.where(np.asarray(obs)[:, 1] >= 0, 2, 0)  # noqa: E731
    r2 = evaluate_returns(lambda: gym.make("MountainCar-v0"), bad, 7, seed=4, n_envs=3)
    r3 = evaluate_returns(lambda: gym.make("MountainCar-v0"), bad, 7, seed=4, n_envs=7)
    assert np.array_equal(r2, r3) and np.all(r2 > -200)


def test_train_gym_validates_and_is_deterministic():
    with pytest.raises(ValueError, match="steps must be an integer"):
        train_gym("MountainCar-v0", 0)
    kw = dict(steps=600, seed=2, eval_every=300, eval_episodes=3, config=TABULAR)
    a, b = train_gym("navbot/MountainCar-v0", **kw), train_gym("navbot/MountainCar-v0", **kw)
    assert a.curve == b.curve and [r["env_steps"] for r in a.curve] == [0, 300, 600]
    assert a.reward_threshold == -55.0


# -- the command line --------------------------------------------------------------------------
def test_cli_writes_curve_and_reports_threshold(tmp_path, capsys):
    from navbot.cli import main

    out = tmp_path / "run"
    args = ["gym", "MountainCar-v0", "--steps", "400", "--eval-every", "200"]
    args += ["--eval-episodes", "2", "--set", "learner=tabular", "--set", "bins=20"]
    assert main(args + ["--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "reward threshold -110.0: not reached" in text and str(out / "curve.png") in text
    rows = list(csv.DictReader(open(out / "curve.csv")))
    assert [int(r["env_steps"]) for r in rows] == [0, 200, 400]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["learner_config"] == {"bins": 20}
    assert summary["solved_at"] is None
    assert main(["gym", "CartPole-v1", "--steps", "10", "--set", "learner=tabular"]) == 2
    assert "obs_bounds" in capsys.readouterr().err
    assert main(["gym", "NoSuchEnv-v0", "--steps", "10"]) == 2
    assert "cannot make Gymnasium env 'NoSuchEnv-v0'" in capsys.readouterr().err


def test_stable_from_is_the_start_of_the_last_solved_stretch():
    from navbot.gym_brain import GymRun

    rows = [{"env_steps": t, "mean_return": r} for t, r in [(0, -200), (5, -100), (10, -150)]]
    run = GymRun("x", 0, rows, -110.0, 5)
    assert run.stable_from is None
    rows.append({"env_steps": 15, "mean_return": -105})
    rows.append({"env_steps": 20, "mean_return": -110})
    assert run.stable_from == 15 and GymRun("x", 0, rows, None, None).stable_from is None
    mean, frac = run.tail()  # evaluations at steps >= 10: -150, -105, -110
    assert mean == pytest.approx(-365 / 3) and frac == pytest.approx(2 / 3)


def test_solve_summary_counts_unsolved_seeds_as_beyond_the_budget():
    from navbot.commands.gym import solve_summary

    s = solve_summary([1000, None, 3000, 2000, None], budget=5000)
    assert s["solved"] == 3 and s["median"] == 3000 and s["max"] is None and s["min"] == 1000
    assert solve_summary([None, None, 10], 50)["median"] is None


def test_navbot_imports_without_gymnasium():
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import navbot, navbot.gym, navbot.gym_brain, navbot.cli\n"
        "assert 'navbot/MountainCar-v0' in navbot.gym.ENV_IDS\n"
        "sys.exit(navbot.cli.main(['gym', 'MountainCar-v0', '--steps', '5']))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert "pip install navbot[gym]" in proc.stderr


def test_navbrain_learns_gymnasium_mountain_car():
    from navbot.gym_brain import default_config
    from navbot.learners import LEARNERS

    if "case-based" not in LEARNERS:
        pytest.skip("the case-based learner is not registered")
    cfg = default_config("MountainCar-v0")
    assert cfg["learner"] == "case-based"
    run = train_gym(
        "MountainCar-v0", 20_000, seed=0, eval_every=20_000, eval_episodes=20, config=cfg
    )
    # a random (or untrained) policy never reaches the flag from the standard start: -200
    assert run.curve[0]["mean_return"] == -200.0
    assert run.curve[-1]["mean_return"] > -170.0, run.curve
    assert run.stats["terminals"] > 20 and run.stats["dropped"] == 0


def test_hill_and_arena_envs_when_their_worlds_exist():
    ids = ngym.registered_ids()
    if "navbot/HillCar-v0" in ids:
        env = gym.make("navbot/HillCar-v0", render_mode="rgb_array")
        obs, _ = env.reset(seed=0)
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        env.step(2)
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        env.close()
    if "navbot/Arena-v0" in ids:
        env = gym.make("navbot/Arena-v0", max_episode_steps=400, render_mode="rgb_array")
        o1 = env.reset(seed=5)[0]
        assert np.array_equal(o1, env.reset(seed=5)[0])
        done, steps = False, 0
        while not done:  # full speed toward the goal (+x of the bot frame)
            _, _, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
            done, steps = term or trunc, steps + 1
        assert steps < 400 or trunc
        assert isinstance(info["time"], float)
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        env.close()
