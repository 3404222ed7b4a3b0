"""Planning over the case base: memory, replay, change tracking, budget, presets, persistence."""

import numpy as np
import pytest
from drivers import car_learner, drive

from navbot.brain import NavBrain
from navbot.evaluation import evaluate_policy
from navbot.experiments.loop import train_run
from navbot.learners import make_learner
from navbot.learners.case_based import PRESETS, CaseBasedConfig
from navbot.spaces import Box, Discrete
from navbot.worlds import make_world

PLAN = {"preset": "planning", "replay": 8, "replay_recent": 2}


def test_presets_fill_only_the_fields_not_given():
    c = CaseBasedConfig(preset="planning", alpha=0.5)
    assert c.alpha == 0.5 and c.replay == PRESETS["planning"]["replay"]
    assert CaseBasedConfig(preset="paper").update == "residual"
    assert CaseBasedConfig(preset="model-free").replay == 0
    assert CaseBasedConfig().replay == 0  # no preset: the field defaults
    with pytest.raises(ValueError, match="preset must be one of"):
        CaseBasedConfig(preset="fast")
    with pytest.raises(ValueError, match="replay_recent"):
        CaseBasedConfig(replay=2, replay_recent=3)


def test_navbrain_default_is_the_default_preset_and_takes_a_preset():
    obs, act = Box(np.zeros(2), np.ones(2)), Discrete(3)
    assert NavBrain(obs, act).learner.config.preset == "planning"
    b = NavBrain(obs, act, preset="model-free")
    assert b.learner.config.preset == "model-free" and b.learner.memory is None
    b = NavBrain(obs, act, {"learner_config": {"tau_s": 0.2}}, preset="paper")
    assert b.learner.config.tau_s == 0.2 and b.learner.config.update == "residual"
    with pytest.raises(ValueError, match="brain preset"):
        NavBrain(obs, act, preset="nope")
    with pytest.raises(ValueError, match="contradicts"):
        NavBrain(obs, act, {"learner_config": {"preset": "paper"}}, preset="planning")


def test_fused_planning_tick_equals_learn_then_act_and_repeats_bit_for_bit():
    w, A = car_learner(PLAN, seed=2)
    drive(w, A, 800, seed=1, fused=True)
    w, B = car_learner(PLAN, seed=2)
    drive(w, B, 800, seed=1, fused=False)
    n = A.cases.n
    assert n == B.cases.n and n > 10
    np.testing.assert_array_equal(A.cases.Q[:n], B.cases.Q[:n])
    st = A.stats()
    assert st["replays"] > 800 * 6 and st["remembered"] > 0


def test_save_and_load_keep_the_memory_and_continue_bit_for_bit():
    w, A = car_learner(PLAN, seed=3)
    obs, a = drive(w, A, 500, seed=4)
    w2, B = car_learner(PLAN, seed=3)
    B.set_state(A.get_state())
    assert B.memory.counters() == A.memory.counters()
    s2 = obs + np.array([0.001, 0.0])
    A.learn(obs, a, -1.0, s2, False)
    B.learn(obs, a, -1.0, s2, False)
    assert A.plan(max_updates=50) == B.plan(max_updates=50) == 50
    n = A.cases.n
    np.testing.assert_array_equal(A.cases.Q[:n], B.cases.Q[:n])
    _, M = car_learner({"preset": "model-free"})
    with pytest.raises(ValueError, match="planning memory"):
        M.set_state(A.get_state())


def test_plan_budget_and_validation():
    w, L = car_learner(PLAN)
    assert L.plan(max_updates=10) == 0  # empty memory
    drive(w, L, 200)
    before = L.cases.Q[: L.cases.n].copy()
    assert L.plan(max_updates=40) == 40
    assert not np.array_equal(before, L.cases.Q[: L.cases.n])
    assert 0 < L.plan(max_updates=1000, max_seconds=0.5) <= 1000
    for bad in ({}, {"max_updates": -1}, {"max_updates": 1.5}, {"max_seconds": float("nan")}):
        with pytest.raises(ValueError, match="max_updates|max_seconds"):
            L.plan(**bad)
    _, M = car_learner({"preset": "model-free"})
    assert M.plan(max_updates=10) == 0


def _warm_spread(L, n=40):
    """Teach the memory the world's typical within-slot mismatch: the same small jitter
    (1e-4 in velocity) in n case-actions far from the tests' state."""
    for i in range(n):
        s = np.array([-1.1 + 0.02 * i, 0.05])
        for t in range(4):
            L.learn(s, 1, -1.0, s + [0.0, 0.001 + 1e-4 * (t % 2)], False)
    assert L.memory.spread[1] >= 100  # warm: surprise is now judged


def test_surprise_drops_the_stale_transitions_of_a_case_action():
    _, L = car_learner({**PLAN, "surprise": 3.0, "shift_min": 0})
    _warm_spread(L)
    s = np.array([-0.5, 0.0])
    for _ in range(3):  # the same transition, three times
        L.learn(s, 2, -1.0, s + [0.0, 0.001], False)
    dropped = L.memory.counters()["dropped"]
    L.learn(s, 2, -1.0, s + [0.0, 0.00105], False)  # within the typical mismatch: kept
    assert L.memory.counters()["dropped"] == dropped
    L.learn(s, 2, -1.0, s + [0.0, -0.001], False)  # the engine now pushes the other way
    assert L.memory.counters()["dropped"] == dropped + 4
    assert L.stats()["remembered"] == L.memory.counters()["nf"]


def test_the_surprise_threshold_follows_the_world_scale():
    # the same change, in a world whose displacements are all 100x larger, is judged alike
    drops = []
    for scale in (1.0, 100.0):
        w = Box([-120.0, -7.0], [50.0, 7.0]) if scale > 1 else Box([-1.2, -0.07], [0.5, 0.07])
        L = make_learner("case-based", w, Discrete(3), {**PLAN, "surprise": 3.0}, 0)
        for i in range(40):
            s = np.array([-1.1 + 0.02 * i, 0.05]) * scale
            for t in range(4):
                L.learn(s, 1, -1.0, s + np.array([0.0, 0.001 + 1e-4 * (t % 2)]) * scale, False)
        s = np.array([-0.5, 0.0]) * scale
        for _ in range(3):
            L.learn(s, 2, -1.0, s + np.array([0.0, 0.001]) * scale, False)
        L.learn(s, 2, -1.0, s + np.array([0.0, -0.001]) * scale, False)
        drops.append(L.memory.counters()["dropped"])
    assert drops[0] == drops[1] > 0


def _reversal_learner():
    """Every case remembers what left (0) and right (2) do; ``visit(push, actions)`` then
    visits every case with those actions under engine ``push`` (-1: reversed, left now does
    what right did and vice versa, everywhere: a consistent displacement)."""
    _, L = car_learner({**PLAN, "surprise": 3.0})
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.uniform(-1.1, 0.3, 120), rng.uniform(-0.05, 0.05, 120)])

    def visit(push, actions=(0, 2), pushes=None):
        for s in states:
            for a in actions:
                x = s + rng.normal(0.0, [0.003, 0.0003])  # around the case's centre
                p = push if pushes is None else pushes[a]
                dv = (a - 1) * 0.001 * p - 0.0025 * np.cos(3 * x[0])
                L.learn(x, a, -1.0, x + [x[1] + dv, dv], False)

    for _ in range(3):
        visit(1.0)
    assert L.memory.spread[2] == 0  # no shift while the world stays the same
    return L, visit


def _assert_remembers_the_new_engine(L):
    # what is remembered of both actions says what the new engine does (their entries from
    # before the change were dropped at the swap)
    mem = L.memory
    f = mem.filled[: mem.counters()["nf"]]
    acts = (f // mem.memory) % 3
    dv = mem.TS2[f, 1] - mem.TS[f, 1] + 0.0025 * np.cos(3 * mem.TS[f, 0])
    np.testing.assert_allclose(dv[acts == 0], 0.001, atol=3e-4)
    np.testing.assert_allclose(dv[acts == 2], -0.001, atol=3e-4)


def test_a_reversed_engine_swaps_the_values_at_the_first_shift():
    # both actions are taken after the reversal: when the first shifts, the other's
    # surprises already agree with the mirrored change, so the two swap at once
    L, visit = _reversal_learner()
    q = L.cases.Q[: L.cases.n].copy()
    visit(-1.0)
    assert L.memory.spread[2] == 1 and L.memory.spread[3] == 1  # one shift, one swap
    n = q.shape[0]
    # the swapped values are the old ones of the other action, moved on by what was
    # learned after the swap (the last visits)
    moved = np.abs(L.cases.Q[:n, 0] - q[:, 2]).mean()
    assert moved < 0.5 * np.abs(q[:, 0] - q[:, 2]).mean()
    _assert_remembers_the_new_engine(L)


def test_a_swap_waits_for_the_other_action_without_evidence():
    # after the reversal only left is taken at first: it shifts (it does what right did),
    # but right has said nothing yet; when right is taken and shifts the other way, the two
    # swap the values they had at left's shift
    L, visit = _reversal_learner()
    q = L.cases.Q[: L.cases.n].copy()
    visit(-1.0, actions=(0,))
    assert L.memory.spread[2] == 1 and L.memory.spread[3] == 0  # shifted, no swap yet
    visit(-1.0, actions=(2,))
    assert L.memory.spread[2] == 2 and L.memory.spread[3] == 1  # both shifted, one swap
    n = q.shape[0]
    assert np.abs(L.cases.Q[:n, 2] - q[:, 0]).mean() < 0.5 * np.abs(q[:, 0] - q[:, 2]).mean()
    visit(-1.0)
    _assert_remembers_the_new_engine(L)


def test_no_swap_when_only_one_action_changed():
    # left now does what right did, right still does what it did: left's entries shift,
    # nothing swaps (right's comparisons hold no surprise)
    L, visit = _reversal_learner()
    q = L.cases.Q[: L.cases.n].copy()
    visit(None, pushes={0: -1.0, 2: 1.0})
    assert L.memory.spread[2] == 1 and L.memory.spread[3] == 0
    n = q.shape[0]
    # right's values were not replaced by left's old ones
    assert np.abs(L.cases.Q[:n, 2] - q[:, 2]).mean() < 0.5 * np.abs(q[:, 0] - q[:, 2]).mean()


def test_planning_learns_sooner_than_model_free():
    res = {}
    for name in ("planning", "model-free"):
        w, L = car_learner({"preset": name}, seed=0)
        train_run(w, L, 3000, 3000, seed=0, eval_grid=8)
        res[name] = evaluate_policy(w, L.greedy_actions, n_grid=10, cap=500).mean
    assert res["planning"] < 0.7 * res["model-free"], res


def test_a_surprise_can_drop_every_action_of_the_case():
    _, L = car_learner({**PLAN, "surprise": 3.0, "surprise_scope": "case", "shift_min": 0})
    _warm_spread(L)
    s = np.array([-0.5, 0.0])
    L.learn(s, 0, -1.0, s + [0.0, -0.001], False)
    for _ in range(2):
        L.learn(s, 2, -1.0, s + [0.0, 0.001], False)
    before = L.memory.counters()["dropped"]
    nf = L.memory.counters()["nf"]
    L.learn(s, 2, -1.0, s + [0.0, -0.001], False)  # surprise in action 2 ...
    assert L.memory.counters()["dropped"] == before + 3  # ... drops action 0's entry too
    assert L.memory.counters()["nf"] == nf - 2


def test_the_memory_grows_with_cases_added_in_bulk():
    w, L = car_learner(PLAN)
    rng = np.random.default_rng(0)
    box = w.observation_space
    L.cases.add_cases(box.low + rng.random((3000, 2)) * box.span, rng.normal(-30, 5, (3000, 3)))
    drive(w, L, 300)
    assert L.memory.case_capacity >= L.cases.capacity >= 3000
    assert L.stats()["remembered"] > 0


def _drive_pair(A, B, steps, hook=None, seed=0):
    """Drive two learners through the same Mountain-Car transitions (A's actions)."""
    w = make_world("mountain-car")
    obs, _ = w.reset(seed=seed)
    a = A.act(obs)
    B.act(obs)
    for t in range(steps):
        if hook is not None:
            hook(t)
        nxt, r, term, trunc, _ = w.step(a)
        if term or trunc:
            for L in (A, B):
                L.learn(obs, a, r, nxt, term)
                L.end_episode()
            obs, _ = w.reset()
            a = A.act(obs)
            B.act(obs)
        else:
            a_prev = a
            a = A.learn_act(obs, a_prev, r, nxt)
            assert B.learn_act(obs, a_prev, r, nxt) == a
            obs = nxt


@pytest.mark.filterwarnings("ignore:case base is full")
@pytest.mark.parametrize("extra", [{}, {"max_cases": 150}, {"index": "brute"}])
def test_the_active_set_caches_change_nothing_bit_for_bit(extra):
    # the replay cache (arena) and the s' -> s reuse against fresh queries every time:
    # with insertions, LRU evictions, a density change and a bulk insertion on the way
    _, A = car_learner({**PLAN, **extra}, seed=5)
    _, B = car_learner({**PLAN, **extra, "replay_cache": 0}, seed=5)

    def hook(t):
        B.cases.pmeta[0] = -1  # B never reuses the last s' active set
        if t == 700:
            for L in (A, B):
                L.cases.set_density(0.08, 0.02, 0.04)
        if t == 1000:
            for L in (A, B):
                L.cases.add_cases(np.array([[-0.5, 0.0], [-0.4, 0.01]]), np.zeros((2, 3)))
                L._grow()

    _drive_pair(A, B, 1400, hook)
    n = A.cases.n
    assert n == B.cases.n and n > 20
    np.testing.assert_array_equal(A.cases.Q[:n], B.cases.Q[:n])
    mem = A.memory
    hits = (mem.CT >= A.cases.clock[1]).sum()
    assert hits > 50 and B.memory.AI.size == 0
    assert A.plan(max_updates=300) == B.plan(max_updates=300) == 300
    np.testing.assert_array_equal(A.cases.Q[:n], B.cases.Q[:n])


@pytest.mark.parametrize("extra", [{}, {"max_cases": 120}])
def test_the_touch_log_keeps_only_active_sets_a_query_gives_back(extra):
    # a cached entry whose buckets a change stamped since: the touch log keeps it only if
    # fresh queries at s and s' give the same ids and weights, bit for bit
    from navbot.learners.casebase_kernels import _query, _to_z, _weights
    from navbot.learners.replay_kernels import _untouched

    w, L = car_learner({**PLAN, **extra}, seed=3)
    drive(w, L, 1500, seed=3)
    cb, mem = L.cases, L.memory
    ca, z = cb.arrays, np.zeros(2)
    ids, d2, wt = np.zeros(cb.capacity, np.int64), np.zeros(cb.capacity), np.zeros(cb.capacity)
    kept = dropped = 0
    for e in mem.filled[: mem.meta[0]["nf"]]:
        ct, terminal, off = mem.CT[e], bool(mem.TT[e]), mem.COFF[e] % mem.AI.size
        stamped = cb.btime[mem.CB[e, 0]] > ct or (not terminal and cb.btime[mem.CB[e, 1]] > ct)
        if ct < cb.clock[1] or mem.ahead[0] - mem.COFF[e] > mem.AI.size or not stamped:
            continue
        same = True
        for side, ts in enumerate((mem.TS, mem.TS2)[: 1 if terminal else 2]):
            _to_z(ts[e], cb.low, cb.factor, z)
            k = _query(ca, cb.params, z, ids, d2)
            _weights(d2, k, cb.inv2s2, wt)
            start = off + (mem.CK[e, 0] if side else 0)
            got = slice(start, start + mem.CK[e, side])
            same &= k == mem.CK[e, side] and np.array_equal(mem.AI[got], ids[:k])
            same &= bool(np.array_equal(mem.AW[got], wt[:k]))
        if _untouched(ca, cb.params, mem.arrays, e, ct, terminal):
            assert same, f"entry {e} kept with changed active sets"
            kept += 1
        else:
            dropped += not same
    assert kept > 0 and dropped > 0


def test_replay_cache_is_validated():
    with pytest.raises(ValueError, match="replay_cache"):
        CaseBasedConfig(preset="planning", replay_cache=-1)
    with pytest.raises(ValueError, match="replay_cache"):
        CaseBasedConfig(preset="planning", replay_cache=1.5)


def test_shaped_rewards_shorten_the_horizon_once_and_it_is_saved():
    _, L = car_learner({"preset": "planning"})
    assert L.config.shaped_gamma == 0.9 and L.gamma == L.config.gamma == 0.99
    s = np.array([-0.5, 0.0])
    for r in (-1.0, -1.0, 5.0):  # a terminal reward of the other sign does not count
        L.learn(s, 1, r, s + [0.001, 0.001], r > 0)
    assert L.gamma == 0.99 and L.learn_params.gamma == 0.99
    L.learn(s, 1, 0.3, s + [0.001, 0.001], False)  # both signs: a shaped reward
    assert L.gamma == L.learn_params.gamma == 0.9
    _, B = car_learner({"preset": "planning"})
    B.set_state(L.get_state())
    assert B.gamma == B.learn_params.gamma == 0.9
    _, M = car_learner({"preset": "planning", "shaped_gamma": 0.0})
    for r in (-1.0, 1.0):
        M.learn(s, 1, r, s + [0.001, 0.001], False)
    assert M.gamma == M.learn_params.gamma == 0.99


def test_replay_work_bounds_the_tick_and_a_loose_bound_changes_nothing():
    def run(work):
        w, L = car_learner({**PLAN, "replay_work": work})
        drive(w, L, 600)
        return L

    free, loose, tight = run(0), run(10**9), run(60)
    assert free.stats()["replays"] == loose.stats()["replays"]
    np.testing.assert_array_equal(free.cases.Q, loose.cases.Q)
    # 60 case rows a tick: about one replay (a Mountain-Car active set holds ~30 cases)
    assert 0 < tight.stats()["replays"] < free.stats()["replays"] / 3
    again = run(60)
    np.testing.assert_array_equal(tight.cases.Q, again.cases.Q)
    # idle-time planning is bounded by its own max_updates, not by the tick's budget
    assert tight.plan(max_updates=40) == 40
