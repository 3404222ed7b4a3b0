"""Case base and case-based learner: query cost from 1e3 to 1e5 cases, 2-D and 8-D, ticks.

Query cost
    Cases are bulk-inserted (``add_cases``); the activation radius shrinks with the density
    (``tau_s = tau0 * (1000 / N)^(1/m)``, m = the data's intrinsic dimension) so every size
    has about the same number of active cases and only the number of stored cases changes.
    The figure is the time per state of one batch greedy call over ``--queries`` random
    states (spatial query + eq. 5 + argmax), hash grid against the brute-force scan, and
    its ratio to the 1e3 figure; "walk" is the same over consecutive states of a random
    walk (steps of tau_s / 4), the access pattern of one bot: scattered queries into 1e5
    cases pay main-memory latency per candidate, which a trajectory mostly does not.
    2-D: uniform states. 8-D: states uniform on a square
    patch of a random 2-D plane through the 8-D box (perceptions lie near a low-dimensional
    manifold), radius scaled to the same expected active count; the hash grid there uses
    cells of 2 tau_s.
Tick cost
    ``act`` + ``learn`` on a Mountain-Car trajectory (world step not timed), 2-D state, 3
    actions, for the numba learner and a plain-numpy reference implementation of the same
    step (vectorized brute force over the cases), side by side on the same transitions.
FRBA
    Batch greedy with continuous 1-D and 2-D actions (grid argmax + golden-section
    refinement) against the 3-action discrete greedy, per state.
Times are thread CPU time (``time.thread_time``), so other processes on a shared machine
inflate them less than wall time would (cache and memory-bandwidth contention remain);
all configurations run round-robin and the figures are medians over rounds.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["add_arguments", "run"]


def add_arguments(p) -> None:
    p.add_argument("--sizes", default="1000,10000,100000", help="case-base sizes")
    p.add_argument("--queries", type=int, default=5000, help="states per batch greedy call")
    p.add_argument("--ticks", type=int, default=5000, help="act+learn ticks per round")
    p.add_argument("--rounds", type=int, default=5, help="round-robin rounds")
    p.add_argument("--train", type=int, default=20000, help="learning steps before the ticks")
    p.add_argument("--tau0", type=float, default=0.1, help="tau_s at 1000 cases")
    p.add_argument("--seed", type=int, default=0)


def _learner(dim: int, n: int, tau: float, index: str, rng, manifold: bool, act=None):
    from navbot.learners import make_learner
    from navbot.spaces import Box, Discrete

    obs = Box(np.zeros(dim), np.ones(dim))
    cfg = {"tau_s": tau, "delta_s": 0.3 * tau, "sigma_s": 0.5 * tau, "index": index}
    L = make_learner("case-based", obs, act or Discrete(3, (-1.0, 0.0, 1.0)), cfg, seed=0)
    L.cases.add_cases(_states(dim, n, rng, manifold), rng.normal(-30, 5, (n, L.n_actions)))
    return L


#: side of the 2-D square patch the 8-D states lie on (its area sets their density)
PLANE = 0.35


def _states(dim: int, n: int, rng, manifold: bool) -> np.ndarray:
    if not manifold:
        return rng.random((n, dim))
    # an orthonormal pair of directions of the 8-D box, fixed across sizes
    basis = np.linalg.qr(np.random.default_rng(1234).normal(size=(dim, 2)))[0].T
    return 0.5 + (rng.random((n, 2)) - 0.5) * PLANE @ basis


def _walk(dim: int, n: int, tau: float, rng, manifold: bool) -> np.ndarray:
    """Consecutive states a bot would query: a random walk with steps of tau_s / 4."""
    side = PLANE if manifold else 1.0
    steps = rng.normal(0, tau / 4 / side, (n, 2))
    u = np.abs((0.5 + np.cumsum(steps, axis=0)) % 2.0)
    u = np.where(u > 1.0, 2.0 - u, u)  # reflect into [0, 1]
    if not manifold:
        return u if dim == 2 else None
    basis = np.linalg.qr(np.random.default_rng(1234).normal(size=(dim, 2)))[0].T
    return 0.5 + (u - 0.5) * PLANE @ basis


class NumpyReference:
    """The same act+learn step written with plain numpy (brute force over the cases)."""

    def __init__(self, L):
        self.L, cb = L, L.cases  # the case base's current lengths (a config may leave them None)
        self.tau2, self.d2, self.s2 = cb.tau_s**2, cb.delta_s**2, cb.sigma_s
        self.Za, self.Qa = cb.Z[: cb.n].copy(), cb.Q[: cb.n].copy()

    def _active(self, z):
        d2 = np.sum((self.Za - z) ** 2, axis=1)
        ids = np.flatnonzero(d2 < self.tau2)
        k = np.exp(-(d2[ids] - d2[ids].min(initial=0)) / (2 * self.s2**2))
        return ids, k / k.sum() if len(ids) else k, d2

    def act(self, s):
        ids, w, _ = self._active((s - self.L.cases.low) * self.L.cases.factor)
        return int(np.argmax(self.L.U @ (w @ self.Qa[ids]))) if len(ids) else 0

    def learn(self, s, a, r, s2, terminal):
        cb, c, U = self.L.cases, self.L.config, self.L.U
        z = (s - cb.low) * cb.factor
        ids, w, d2 = self._active(z)
        if len(ids) == 0 or d2[ids].min() >= self.d2:
            qnew = w @ self.Qa[ids] if len(ids) else r * U[a]
            self.Za, self.Qa = np.vstack([self.Za, z]), np.vstack([self.Qa, qnew])
            ids, w, _ = self._active(z)
        qsa = U[a] @ (w @ self.Qa[ids])
        boot = 0.0
        if not terminal:
            ids2, w2, _ = self._active((s2 - cb.low) * cb.factor)
            if len(ids2):
                boot = np.max(U @ (w2 @ self.Qa[ids2]))
        delta = r + c.gamma * boot - qsa
        g = np.outer(w, U[a])
        self.Qa[ids] += c.alpha * delta * g / np.sum(g**2)
        return delta


def _time_ticks(target, transitions) -> float:
    t0 = time.thread_time()
    for s, a, r, s2, te in transitions:
        target.act(s)
        target.learn(s, a, r, s2, te)
    return (time.thread_time() - t0) / len(transitions)


def _retrieval_configs(args, sizes: list[int], rng) -> dict:
    """(dim, cases, index) -> (learner, query states), for grid, brute and walk."""
    configs = {}
    for dim, manifold in ((2, False), (8, True)):
        for n in sizes:
            # same expected active count in both: the 8-D patch has area PLANE^2
            tau = args.tau0 * (1000.0 / n) ** 0.5 * (PLANE if manifold else 1.0)
            for index in ("grid", "brute"):
                if index == "brute" and n > 10000:
                    continue  # seconds per call; the trend is clear by then
                L = _learner(dim, n, tau, index, rng, manifold)
                q = _states(dim, args.queries, rng, manifold)
                L.greedy_actions(q[:10])  # load the compiled kernels outside the timing
                configs[(dim, n, index)] = (L, q)
                if index == "grid":
                    configs[(dim, n, "walk")] = (L, _walk(dim, args.queries, tau, rng, manifold))
    return configs


def _trajectory(args, world) -> tuple[object, list]:
    """A case-based learner trained --train Mountain-Car steps, and the next --ticks
    transitions."""
    from navbot.learners import make_learner

    L = make_learner("case-based", world.observation_space, world.action_space, {}, seed=0)
    obs, _ = world.reset(seed=args.seed)
    transitions = []
    for t in range(args.train + args.ticks):
        a = L.act(obs)
        nxt, r, te, tr, _ = world.step(a)
        if t >= args.train:
            transitions.append((obs, a, r, nxt, te))
        else:
            L.learn(obs, a, r, nxt, te)
        obs = nxt if not (te or tr) else world.reset()[0]
    return L, transitions


def _print_retrieval(med: dict, configs: dict, sizes: list[int], rounds: int) -> None:
    print(f"batch greedy, CPU microseconds per state (median of {rounds} rounds)")
    for dim, label in ((2, "2-D uniform"), (8, "8-D near a 2-D plane")):
        base = med[(dim, sizes[0], "grid")]
        for n in sizes:
            g = med[(dim, n, "grid")]
            act = configs[(dim, n, "grid")][0]
            k = np.mean(
                [len(act.cases.neighbours(s)[0]) for s in configs[(dim, n, "grid")][1][:200]]
            )
            line = f"  {label:<22} {n:>7} cases  ~{k:4.1f} active  grid {g:7.2f} ({g / base:4.2f}x)"
            wk = med[(dim, n, "walk")]
            line += f"  walk {wk:6.2f} ({wk / med[(dim, sizes[0], 'walk')]:4.2f}x)"
            if (dim, n, "brute") in med:
                b = med[(dim, n, "brute")]
                line += f"  brute {b:8.2f} ({b / g:5.1f}x grid)"
            print(line)


def run(args) -> int:
    from navbot.learners import make_learner
    from navbot.spaces import Box
    from navbot.worlds import make_world

    if args.train < 0 or args.ticks < 1 or args.rounds < 1:
        raise ValueError(
            f"--train must be >= 0, --ticks >= 1 and --rounds >= 1, got {args.train}, "
            f"{args.ticks} and {args.rounds}"
        )
    rng = np.random.default_rng(args.seed)
    sizes = [int(x) for x in args.sizes.split(",")]
    configs = _retrieval_configs(args, sizes, rng)
    # ticks: a Mountain-Car trajectory, learner trained --train steps first
    world = make_world("mountain-car")
    L, transitions = _trajectory(args, world)
    state = L.get_state()
    _time_ticks(L, transitions[:100])
    _time_ticks(NumpyReference(L), transitions[:100])
    # continuous FRBA
    cont = {}
    for k in (1, 2):
        act = Box(-np.ones(k), np.ones(k))
        cont[k] = _learner(2, 1000, args.tau0, "grid", rng, False, act=act)
    disc = _learner(2, 1000, args.tau0, "grid", rng, False)
    fq = rng.random((args.queries, 2))
    for M in (*cont.values(), disc):
        M.greedy_actions(fq[:10])  # compile outside the timing

    res: dict = {}
    for _ in range(args.rounds):
        for key, (M, q) in configs.items():
            t0 = time.thread_time()
            M.greedy_actions(q)
            res.setdefault(key, []).append((time.thread_time() - t0) / len(q))
        for name in ("numba", "numpy"):
            fresh = make_learner(
                "case-based", world.observation_space, world.action_space, {}, seed=0
            )
            fresh.set_state(state)
            target = fresh if name == "numba" else NumpyReference(fresh)
            res.setdefault(name, []).append(_time_ticks(target, transitions))
        for key, M in (("frba1", cont[1]), ("frba2", cont[2]), ("discrete", disc)):
            t0 = time.thread_time()
            M.greedy_actions(fq)
            res.setdefault(key, []).append((time.thread_time() - t0) / len(fq))
    med = {k: float(np.median(v)) * 1e6 for k, v in res.items()}

    _print_retrieval(med, configs, sizes, args.rounds)
    print(f"act+learn tick, Mountain-Car, {L.stats()['items']} cases (world step not timed)")
    print(
        f"  numba {med['numba']:.1f} us, numpy reference {med['numpy']:.1f} us "
        f"({med['numpy'] / med['numba']:.1f}x slower)"
    )
    print("greedy retrieval per state, 1000 cases")
    d = med["discrete"]
    print(
        f"  discrete 3 actions {d:.2f} us; FRBA 1-D (7 grid points) {med['frba1']:.2f} us "
        f"({med['frba1'] / d:.1f}x); FRBA 2-D (49 grid points) {med['frba2']:.2f} us "
        f"({med['frba2'] / d:.1f}x)"
    )
    return 0
