"""Shared test drivers: a case-based learner on a world, driven through its episodes."""

import numpy as np

from navbot.learners import make_learner
from navbot.learners.case_based import CaseBasedConfig, CaseBasedLearner
from navbot.spaces import Box, Discrete
from navbot.worlds import make_world


def car_learner(config, seed=0, world="mountain-car"):
    w = make_world(world)
    return w, make_learner("case-based", w.observation_space, w.action_space, config, seed)


def drive(w, L, steps, seed=0, fused=True, probe=None):
    """``steps`` ticks of act and learn (``learn_act`` when ``fused``), resetting at episode
    ends; ``probe`` states get a greedy query every 7 ticks. Returns the last (obs, action)."""
    obs, _ = w.reset(seed=seed)
    a = L.act(obs)
    for t in range(steps):
        nxt, r, term, trunc, _ = w.step(a)
        if term or trunc:
            L.learn(obs, a, r, nxt, term)
            L.end_episode()
            obs, _ = w.reset()
            a = L.act(obs)
        elif fused:
            a = L.learn_act(obs, a, r, nxt)
            obs = nxt
        else:
            L.learn(obs, a, r, nxt, False)
            obs = nxt
            a = L.act(obs)
        if probe is not None and t % 7 == 0:
            L.greedy_actions(probe)  # a pure query
    return obs, a


def walk4(config, steps, seed=0, learner=None, episode=0):
    """A 4-D random walk whose reward depends on inputs 0 and 1 only (learn, not learn_act);
    an episode ends every ``episode`` steps (0: never). Returns the learner."""
    obs = Box(np.zeros(4), np.ones(4))
    L = learner or CaseBasedLearner(obs, Discrete(2), CaseBasedConfig(**config), seed)
    rng = np.random.default_rng(seed)
    s = rng.uniform(0, 1, 4)
    for t in range(steps):
        a = L.act(s)
        s2 = np.clip(s + rng.normal(0, 0.05, 4), 0, 1)
        r = float(np.sin(6 * s[0]) + s[1] * (1 if a else -1))
        end = episode > 0 and t % episode == episode - 1
        L.learn(s, a, r, s2, end)
        if end:
            L.end_episode()
        s = s2
    return L
