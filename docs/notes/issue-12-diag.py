"""Issue 12, session 6: where the trained greedy policy leaves option 0, and what it costs per pair.

    python3 docs/notes/issue-12-diag.py scenarios/arena-ice.toml SEED MINUTES [OVERRIDES]

Trains one seed as ``train_arena`` does (the same world, brain and evaluation seeds, no
evaluations on the way), then drives the scenario's evaluation pairs with option 0 alone
and with the greedy learner, one bot per pair so the per-pair times line up; prints the
option shares by goal distance and speed, and the four worst pairs' option sequences (A C E
K: the scenario's options in order), shield overrides (S), inputs and Q-values.
OVERRIDES: ``w.FIELD=VALUE`` for the world, ``FIELD=VALUE`` for the learner config (Python
literals, e.g. ``w.extra_obs=['stop']`` or ``gamma=0.98``).
"""

import sys
import time
import tomllib

import numpy as np

import navbot.worlds.arena.options as O_
from navbot.brain import NavBrain
from navbot.experiments.arena_eval import eval_pairs, evaluate
from navbot.experiments.arena_train import run_seeds
from navbot.worlds.arena import Arena

scen = sys.argv[1]
seed = int(sys.argv[2])
minutes = float(sys.argv[3])
over = dict(a.split("=", 1) for a in sys.argv[4:])
raw = tomllib.loads(open(scen).read())
wcfg = dict(raw["world"])
lcfg = dict(next(iter(raw["learners"].values()))["config"])
for k, v in over.items():
    val = eval(v)
    if k.startswith("w."):
        wcfg[k[2:]] = val
    else:
        lcfg[k] = val
print("world", wcfg, "\nlearner", lcfg)
ws, bs, es = run_seeds(seed)
world = Arena(dict(wcfg), seed=ws)
brain = NavBrain(
    world.observation_space,
    world.action_space,
    {"learner": "case-based", "learner_config": lcfg},
    seed=bs % (2**31),
)
pairs = eval_pairs(world, raw.get("eval_goals", 40), es)
n = len(world.bots)
ids = list(range(n))
steps = int(round(minutes * 60 / world.decision_dt))
obs = world.observe()
opt_hist = np.zeros(len(wcfg["options"]), int)
t0 = time.process_time()
for _ in range(steps):
    acts = brain.act_batch(obs, agent_ids=ids)
    opt_hist += np.bincount(acts, minlength=len(opt_hist))
    obs, rew, term, trunc, info = world.step(acts)
    brain.reward_batch(
        rew, terminal=term, truncated=trunc & ~term, agent_ids=ids, final_obs=info["final_obs"]
    )
print(
    f"train {minutes} min: {time.process_time() - t0:.1f} s CPU, cases {brain.stats()['cases']}, "
    f"options chosen {opt_hist / opt_hist.sum()}, shielded {world.shield_stats}"
)

log = []
_orig = O_._shield
shlog = []


def _sh(world, out, *args):
    before = int(world.shield_stats[0])
    _orig(world, out, *args)
    shlog.append(int(world.shield_stats[0]) - before)


O_._shield = _sh


def make_pol(learned):
    def pol(o):
        if learned:
            a = brain.act_batch(o, explore=False)
        else:
            a = np.zeros(len(o), int)
        log.append((o.copy(), a.copy(), learned))
        return a

    return pol


res = {}
for name, learned in (("arrive", False), ("learner", True)):
    r = evaluate(wcfg, world.layout, pairs, make_pol(learned), 1, es)
    res[name] = r
    print(name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})


# per-pair times (1 bot: records in pair order)
def per_pair(learned):
    cfg = {**wcfg}
    times = []
    for s, g in pairs:
        r = evaluate(cfg, world.layout, [(s, g)], make_pol(learned), 1, es)
        times.append(r["mean_time"])
    return np.array(times)


ta, tl = per_pair(False), per_pair(True)
d = tl - ta
print(
    f"per pair: learner - arrive (s): mean {d.mean():.3f}, worse in {(d > 0.05).sum()}, "
    f"better in {(d < -0.05).sum()} (>0.05 s)"
)
print("diffs sorted", np.round(np.sort(d), 2))
# option use by context in the learner's evaluation decisions
O = np.concatenate([o for o, a, l in log if l])
A = np.concatenate([a for o, a, l in log if l])
names = world.observation_space.names if hasattr(world.observation_space, "names") else None
print("obs names", names)
print("learner eval option shares", np.bincount(A, minlength=len(opt_hist)) / len(A))
gd = O[:, 0]


def share(a):
    return np.round(np.bincount(a, minlength=len(opt_hist)) / max(len(a), 1), 3)


for lo, hi in ((0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.01)):
    m = (gd >= lo) & (gd < hi)
    print(f"goal_dist [{lo},{hi}) n={m.sum()}", share(A[m]))
vx = O[:, 1]
for lo, hi in ((-1, 0.3), (0.3, 0.6), (0.6, 0.9), (0.9, 1.01)):
    m = (vx >= lo) & (vx < hi)
    print(f"v_x [{lo},{hi}) n={m.sum()}", share(A[m]))

# the worst pairs: option sequence
order = np.argsort(-d)[:4]
for j in order:
    log.clear()
    shlog.clear()
    s, g = pairs[j]
    r = evaluate(wcfg, world.layout, [(s, g)], make_pol(True), 1, es)
    seq = np.concatenate([a for o, a, l in log])
    ob = np.concatenate([o for o, a, l in log])
    print(f"pair {j} start {np.round(s, 2)} goal {np.round(g, 2)} learner {tl[j]:.2f} s")
    print(f"  option 0 alone {ta[j]:.2f} s, reached {r['success']}")
    print("  options", "".join("ACEK"[k] for k in seq))
    print("  sh     ", "".join("S" if x else "." for x in shlog))
    print("  vy", " ".join(f"{x:.2f}" for x in ob[::5, 2]))
    print("  gd", " ".join(f"{x:.2f}" for x in ob[::5, 0]))
    print("  vx", " ".join(f"{x:.2f}" for x in ob[::5, 1]))
    q = brain.learner.q_values(ob[::5])
    print("  q(every 5th)", np.round(q[:12], 2).tolist())
