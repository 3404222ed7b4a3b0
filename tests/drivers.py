"""Shared test drivers: a case-based learner on a world, driven through its episodes."""

from navbot.learners import make_learner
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
