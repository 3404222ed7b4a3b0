"""navbot serve: act+reward round trips beside in-process NavBrain, throughput, fuzz.

A ``navbot serve`` subprocess (defaults, except a 64 KiB line cap for the fuzz) hosts the
brains; this process is the client. Figures, all measured in one run so that load from
other processes hits them alike:

- one Mountain-Car bot: p50/p99 wall time of ``act`` + ``reward`` (the world step is not
  timed), in-process NavBrain against the server, the server both sequentially (two round
  trips) and pipelined (the reward and the next act in one write: one round trip);
- 100 bots per message: ``act_batch`` + ``reward_batch`` of 100 bots, the same three ways;
- throughput with 1, 10 and 100 concurrent clients (asyncio connections from this
  process, each a bot that acts, steps its own Mountain-Car and rewards, sharing one
  brain), and the floor run: 100 clients x 10,000 ticks, checked against the stats:
  no error reply, every act's transition learned, counters equal to what was sent;
- the fuzz: 10,000 malformed lines (navbot.serve.fuzz), 0 crashes, hangs, state changes.

Floors (issue 15): 1-bot p50 <= 150 us; 100-bot batch <= 3x in-process; the 100 x 10,000
run clean; the fuzz clean.
"""

from __future__ import annotations

import asyncio
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

__all__ = ["add_arguments", "run"]

OBS = {"low": [-1.2, -0.07], "high": [0.5, 0.07]}
ACTS = {"n": 3}
PRESET = {"preset": "model-free"}  # set by run()


def add_arguments(p) -> None:
    p.add_argument("--ticks", type=int, default=5000, help="timed ticks per latency figure")
    p.add_argument("--rounds", type=int, default=10, help="round-robin chunks per figure")
    p.add_argument("--bots", type=int, default=100, help="bots per batch message")
    p.add_argument("--batch-ticks", type=int, default=500, help="timed batch ticks")
    p.add_argument("--clients", default="1,10,100", help="concurrent client counts")
    p.add_argument("--client-ticks", type=int, default=1000, help="ticks per client (throughput)")
    p.add_argument("--floor-clients", type=int, default=100)
    p.add_argument("--floor-ticks", type=int, default=10_000, help="0: skip the floor run")
    p.add_argument("--fuzz", type=int, default=10_000, help="malformed lines (0: skip)")
    p.add_argument(
        "--preset",
        default="model-free",
        help="the brains' preset; model-free: the tick without planning replays, so the "
        "figures show the cost of serving (planning adds the same replays on both sides)",
    )
    p.add_argument(
        "--parts",
        default="latency,batch,throughput,floor,fuzz",
        help="which figures to measure, comma-separated",
    )
    p.add_argument(
        "--busy-poll-us",
        type=float,
        default=200.0,
        help="also time a second server started with this --busy-poll-us, its client "
        "polling as long (0: skip those rows)",
    )
    p.add_argument(
        "--placement",
        choices=("os", "spread", "same"),
        default="os",
        help="CPUs of the server(s) and this process: os leaves it to the scheduler; spread "
        "pins the servers to the last CPU and this process to the first (what an idle "
        "machine's scheduler does); same pins all to the first",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")


def _start_server(store: str, busy_poll_us: float = 0.0) -> tuple[subprocess.Popen, int]:
    cmd = [sys.executable, "-m", "navbot", "serve", "--port", "0", "--max-message-bytes", "65536"]
    cmd += ["--busy-poll-us", f"{busy_poll_us:g}"]
    env = dict(os.environ)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    cmd += ["--dir", store, "--autosave", "0"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, env=env, text=True)
    line = p.stdout.readline()
    if "listening on" not in line:
        p.kill()
        raise RuntimeError(f"navbot serve did not start: {line!r}")
    return p, int(line.split("listening on ")[1].split()[0].rsplit(":", 1)[1])


class _Local:
    """One bot ticking an in-process NavBrain."""

    def __init__(self, seed: int):
        from navbot.brain import NavBrain
        from navbot.worlds import MountainCar

        self.brain = NavBrain(OBS, ACTS, seed=seed, preset=PRESET["preset"])
        self.world = MountainCar(max_episode_steps=200)
        self.obs = self.world.reset(seed=seed)[0]

    def run(self, ticks: int) -> np.ndarray:
        pc, out = time.perf_counter_ns, np.empty(ticks, dtype=np.int64)
        brain, world, obs = self.brain, self.world, self.obs
        for t in range(ticks):
            t0 = pc()
            a = brain.act(obs)
            t1 = pc()
            nxt, r, term, trunc, _ = world.step(a)
            t2 = pc()
            brain.reward(r, terminal=term, truncated=trunc, final_obs=nxt if trunc else None)
            out[t] = t1 - t0 + pc() - t2
            obs = world.reset()[0] if term or trunc else nxt
        self.obs = obs
        return out


class _Remote:
    """One bot ticking a served brain. ``mode``: "sequential" (act, then reward: two round
    trips), "pipelined" (the reward and the next act in one write: one round trip) or
    "reward_act" (one message and one reply a tick)."""

    def __init__(self, port: int, name: str, seed: int, mode: str, busy_poll: float = 0.0):
        from navbot.serve import Client
        from navbot.worlds import MountainCar

        self.c = Client(port=port, timeout=300, busy_poll=busy_poll)
        self.c.create(name, OBS, ACTS, seed=seed, preset=PRESET["preset"])
        self.world = MountainCar(max_episode_steps=200)
        self.obs = self.world.reset(seed=seed)[0]
        self.mode = mode
        self.last = None  # pipelined, reward_act: the reward still to send with the next act

    def _send_act(self, c, o) -> int:
        if self.mode == "reward_act":
            msg = {"op": "reward_act", "obs": o}
            if self.last is not None:
                msg |= self.last
            return c.check(c.request(msg))["action"]
        if self.last is None:
            c.send({"op": "act", "obs": o})
        else:
            c.send_many([{"op": "reward", **self.last}, {"op": "act", "obs": o}])
            c.check(c.receive())
        return c.check(c.receive())["action"]

    def run(self, ticks: int) -> np.ndarray:
        pc, out = time.perf_counter_ns, np.empty(ticks, dtype=np.int64)
        c, world, obs = self.c, self.world, self.obs
        one_trip = self.mode != "sequential"
        for t in range(ticks):
            o = obs.tolist()
            t0 = pc()
            a = self._send_act(c, o) if one_trip else c.act(o)
            t1 = pc()
            nxt, r, term, trunc, _ = world.step(a)
            msg = {"r": r}
            if term:
                msg["terminal"] = True
            if trunc:
                msg["truncated"], msg["final_obs"] = True, nxt.tolist()
            if one_trip:
                self.last = msg
                out[t] = t1 - t0
            else:
                t2 = pc()
                c.check(c.request({"op": "reward", **msg}))
                out[t] = t1 - t0 + pc() - t2
            obs = world.reset()[0] if term or trunc else nxt
        self.obs = obs
        return out


class _LocalBatch:
    def __init__(self, bots: int, seed: int):
        from navbot.brain import NavBrain
        from navbot.worlds import MountainCar

        self.brain = NavBrain(OBS, ACTS, seed=seed, preset=PRESET["preset"])
        self.world = MountainCar()
        self.rng = np.random.default_rng(seed)
        self.box = self.world.observation_space
        self.S = self.rng.uniform(self.box.low, self.box.high, size=(bots, 2))
        self.ids = [f"b{i}" for i in range(bots)]

    def run(self, ticks: int) -> np.ndarray:
        pc, out = time.perf_counter_ns, np.empty(ticks, dtype=np.int64)
        R = np.full(len(self.S), -1.0)
        for t in range(ticks):
            t0 = pc()
            A = self.brain.act_batch(self.S, agent_ids=self.ids)
            t1 = pc()
            S2, term = self.world.batch_step(self.S, A)
            t2 = pc()
            self.brain.reward_batch(R, terminal=term, agent_ids=self.ids)
            out[t] = t1 - t0 + pc() - t2
            fresh = self.rng.uniform(self.box.low, self.box.high, size=self.S.shape)
            self.S = np.where(term[:, None], fresh, S2)
        return out


class _RemoteBatch(_LocalBatch):
    def __init__(
        self, port: int, name: str, bots: int, seed: int, pipelined: bool, busy_poll: float = 0.0
    ):
        super().__init__(bots, seed)
        from navbot.serve import Client

        self.c = Client(port=port, timeout=300, busy_poll=busy_poll)
        self.c.create(name, OBS, ACTS, seed=seed, preset=PRESET["preset"])
        self.pipelined = pipelined
        self.last = None

    def run(self, ticks: int) -> np.ndarray:
        pc, out = time.perf_counter_ns, np.empty(ticks, dtype=np.int64)
        c, rewards = self.c, [-1.0] * len(self.S)
        for t in range(ticks):
            act = {"op": "act_batch", "obs": self.S.tolist(), "agents": self.ids}
            t0 = pc()
            if self.pipelined:
                if self.last is None:
                    c.send(act)
                else:
                    c.send_many([self.last, act])
                    c.check(c.receive())
                A = np.array(c.check(c.receive())["actions"])
                t1 = t2 = pc()
            else:
                A = np.array(c.check(c.request(act))["actions"])
                t1 = pc()
            S2, term = self.world.batch_step(self.S, A)
            msg = {"op": "reward_batch", "rewards": rewards, "agents": self.ids}
            msg["terminal"] = term.tolist()
            if self.pipelined:
                self.last = msg
                out[t] = t1 - t0
            else:
                t2 = pc()
                c.check(c.request(msg))
                out[t] = t1 - t0 + pc() - t2
            fresh = self.rng.uniform(self.box.low, self.box.high, size=self.S.shape)
            self.S = np.where(term[:, None], fresh, S2)
        return out


def _place(placement: str, server_pids: list[int]) -> str:
    """Pin the servers and this process as ``--placement`` says; returns what was done."""
    if placement == "os":
        return "os"
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if len(cpus) < 2:
        return f"os ({placement} needs 2 CPUs and sched_setaffinity)"
    server_cpu = cpus[-1] if placement == "spread" else cpus[0]
    for pid in server_pids:
        os.sched_setaffinity(pid, {server_cpu})
    os.sched_setaffinity(0, {cpus[0]})
    return f"{placement} (servers on CPU {server_cpu}, bench on CPU {cpus[0]})"


def _server_cpu(bot) -> float:
    return bot.c.stats()["server"]["cpu_seconds"] if hasattr(bot, "c") else 0.0


def _round_robin(configs: dict, ticks: int, rounds: int) -> tuple[dict, dict]:
    """Wall times (us) per tick, and CPU us per tick: (this process, the server)."""
    for bot in configs.values():  # warm-up: numba, caches, connections
        bot.run(max(50, ticks // (10 * rounds)))
    chunk = max(1, ticks // rounds)
    samples: dict = {k: [] for k in configs}
    cpu = {k: [0.0, 0.0] for k in configs}
    for _ in range(rounds):
        for name, bot in configs.items():
            s0, c0 = _server_cpu(bot), time.thread_time()
            samples[name].append(bot.run(chunk))
            c1 = time.thread_time()
            cpu[name][0] += c1 - c0
            cpu[name][1] += _server_cpu(bot) - s0
    n = chunk * rounds
    per_tick = {k: (1e6 * v[0] / n, 1e6 * v[1] / n) for k, v in cpu.items()}
    return {k: np.concatenate(v) / 1000.0 for k, v in samples.items()}, per_tick


async def _client_bot(port: int, name: str, ticks: int, seed: int, counts: dict) -> None:
    """One game client: connect, share the brain, tick its own Mountain-Car ``ticks`` times."""
    from navbot.serve.protocol import PROTOCOL_VERSION
    from navbot.worlds import MountainCar

    reader, writer = await asyncio.open_connection("127.0.0.1", port, limit=1 << 20)

    async def request(msg: dict) -> dict:
        writer.write(json.dumps(msg, separators=(",", ":")).encode() + b"\n")
        reply = json.loads(await reader.readline())
        if not reply.get("ok"):
            counts["errors"] += 1
        return reply

    await request({"op": "hello", "v": PROTOCOL_VERSION})
    await request({"op": "load", "name": name})
    world = MountainCar(max_episode_steps=200)
    obs = world.reset(seed=seed)[0]
    for t in range(ticks):
        a = (await request({"op": "act", "obs": obs.tolist()}))["action"]
        counts["acts"] += 1
        nxt, r, term, trunc, _ = world.step(a)
        last = t == ticks - 1
        msg = {"op": "reward", "r": r}
        if term or last:  # the last tick ends as terminal: nothing is left pending
            msg["terminal"] = True
            counts["terminals"] += 1
        elif trunc:
            msg["truncated"], msg["final_obs"] = True, nxt.tolist()
            counts["truncations"] += 1
        await request(msg)
        obs = world.reset()[0] if term or trunc else nxt
    writer.close()
    await writer.wait_closed()


def _throughput(
    port: int, name: str, clients: int, ticks: int, seed: int, progress: bool = False
) -> dict:
    from navbot.serve import Client

    admin = Client(port=port, timeout=300)
    admin.create(name, OBS, ACTS, seed=seed, preset=PRESET["preset"])
    counts = {"acts": 0, "errors": 0, "terminals": 0, "truncations": 0}

    async def report():
        t0, total = time.perf_counter(), clients * ticks
        while True:
            await asyncio.sleep(30)
            rate = counts["acts"] / (time.perf_counter() - t0)
            print(
                f"      {counts['acts']:,} / {total:,} ticks, {rate:,.0f}/s, "
                f"{counts['errors']} errors",
                flush=True,
            )

    async def main():
        ticker = asyncio.ensure_future(report()) if progress else None
        await asyncio.gather(
            *(_client_bot(port, name, ticks, seed + 1 + i, counts) for i in range(clients))
        )
        if ticker is not None:
            ticker.cancel()

    t0 = time.perf_counter()
    asyncio.run(main())
    wall = time.perf_counter() - t0
    st = admin.stats()["brain"]
    admin.close()
    sent = clients * ticks
    ok = (
        counts["errors"] == 0
        and counts["acts"] == sent
        and st["ticks"] == sent
        and st["transitions"] == sent
        and st["dropped"] == 0
        and st["pending"] == 0
        and st["abandoned"] == 0
        and st["terminals"] == counts["terminals"]
        and st["truncations"] == counts["truncations"]
    )
    return {
        "clients": clients,
        "ticks_per_client": ticks,
        "sent_acts": counts["acts"],
        "errors": counts["errors"],
        "brain_ticks": st["ticks"],
        "brain_transitions": st["transitions"],
        "brain_dropped": st["dropped"],
        "brain_pending": st["pending"],
        "brain_terminals": st["terminals"],
        "sent_terminals": counts["terminals"],
        "brain_truncations": st["truncations"],
        "sent_truncations": counts["truncations"],
        "seconds": wall,
        "ticks_per_s": sent / wall,
        "stats_match": bool(ok),
    }


def _report_latencies(res: dict, prefix: str, times: dict, ratio_digits: int) -> tuple:
    """Print p50/p99 of each timed variant against the in-process one and record them in
    ``res`` as ``{prefix}_{variant}``; returns the in-process (p50, p99)."""
    base = _pct(times["in-process"])
    for k, v in times.items():
        p50, p99 = _pct(v)
        res[f"{prefix}_{k}"] = {"p50_us": p50, "p99_us": p99}
        ratio = f"{p50 / base[0]:.{ratio_digits}f}"
        print(f"    {k:<38} p50 {p50:8.1f}  p99 {p99:8.1f}  ({ratio}x in-process)")
    return base


def _print_cpu(res: dict, key: str, cpu: dict) -> None:
    local = cpu["in-process"][0]
    parts = []
    for k, (client, server) in cpu.items():
        res[f"{key}_{k}"]["cpu_client_us"] = client
        res[f"{key}_{k}"]["cpu_server_us"] = server
        if k != "in-process":
            parts.append(
                f"{k}: server {server:.1f} + client {client:.1f} = {server + client:.1f} "
                f"({(server + client) / local:.2f}x)"
            )
    print(
        f"    CPU per tick (load-independent; the world step included): in-process {local:.1f}"
        f" us; " + "; ".join(parts)
    )


def _pct(x: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(x, 50)), float(np.percentile(x, 99))


def _latency_part(args, res: dict, port: int, busy_port: int | None, busy_row: str) -> None:
    spin = args.busy_poll_us / 1e6
    bots = {
        "in-process": _Local(args.seed),
        "served": _Remote(port, "lat1", args.seed, "sequential"),
        "served, pipelined": _Remote(port, "lat1p", args.seed, "pipelined"),
        "served, reward_act": _Remote(port, "lat1r", args.seed, "reward_act"),
    }
    if busy_port is not None:
        bots[busy_row] = _Remote(busy_port, "lat1b", args.seed, "sequential", busy_poll=spin)
        bots[busy_row + ", reward_act"] = _Remote(
            busy_port, "lat1rb", args.seed, "reward_act", busy_poll=spin
        )
        # a client that blocks in recv, as the Godot and JS clients do: only the server polls
        bots[busy_row + ", server only"] = _Remote(busy_port, "lat1s", args.seed, "sequential")
        bots[busy_row + ", server only, reward_act"] = _Remote(
            busy_port, "lat1rs", args.seed, "reward_act"
        )
    one, one_cpu = _round_robin(bots, args.ticks, args.rounds)
    print(f"  one bot, act+reward, {len(one['in-process'])} ticks (us, wall):")
    _report_latencies(res, "one", one, ratio_digits=1)
    _print_cpu(res, "one", one_cpu)
    rows = {"served": "", "served, reward_act": "_reward_act", busy_row: "_busy_poll"}
    rows[busy_row + ", reward_act"] = "_busy_poll_reward_act"
    rows[busy_row + ", server only"] = "_busy_poll_server_only"
    rows[busy_row + ", server only, reward_act"] = "_busy_poll_server_only_reward_act"
    for row, suffix in rows.items():
        if row not in one:
            continue
        got = res[f"one_{row}"]
        p50 = got["p50_us"]
        res["floor_one_bot_p50" + suffix] = p50 <= 150
        print(
            f"    floor: {row} p50 {p50:.1f} us <= 150 us: {'met' if p50 <= 150 else 'MISSED'}"
            f" (CPU a tick: server {got['cpu_server_us']:.1f} + client "
            f"{got['cpu_client_us']:.1f} us)"
        )


def _batch_part(args, res: dict, port: int, busy_port: int | None, busy_row: str) -> None:
    n, seed = args.bots, args.seed
    bots = {
        "in-process": _LocalBatch(n, seed),
        "served": _RemoteBatch(port, "bat", n, seed, pipelined=False),
        "served, pipelined": _RemoteBatch(port, "batp", n, seed, True),
    }
    if busy_port is not None:
        bots[busy_row] = _RemoteBatch(busy_port, "batb", n, seed, False, args.busy_poll_us / 1e6)
    bat, bat_cpu = _round_robin(bots, args.batch_ticks, args.rounds)
    print(
        f"  {n} bots per message, act_batch+reward_batch, "
        f"{len(bat['in-process'])} ticks (us, wall):"
    )
    base = _report_latencies(res, "batch", bat, ratio_digits=2)
    _print_cpu(res, "batch", bat_cpu)
    ratio = res["batch_served"]["p50_us"] / base[0]
    res["batch_ratio"] = ratio
    res["floor_batch"] = ratio <= 3.0
    print(
        f"    floor: served / in-process p50 {ratio:.2f}x <= 3x: "
        f"{'met' if ratio <= 3 else 'MISSED'}"
    )


def _throughput_part(args, res: dict, port: int, clients: list[int]) -> None:
    print(f"  throughput, clients sharing one brain, {args.client_ticks} ticks each:")
    res["throughput"] = []
    for n in clients:
        t = _throughput(port, f"tp{n}", n, args.client_ticks, args.seed)
        res["throughput"].append(t)
        print(
            f"    {n:>4} client(s): {t['ticks_per_s']:9,.0f} act+reward ticks/s "
            f"({t['seconds']:.1f} s), stats match: {t['stats_match']}"
        )


def _floor_part(args, res: dict, port: int) -> None:
    print(f"  floor run: {args.floor_clients} clients x {args.floor_ticks} ticks ...", flush=True)
    t = _throughput(port, "floor", args.floor_clients, args.floor_ticks, args.seed, progress=True)
    res["floor_run"] = t
    print(
        f"    {t['sent_acts']:,} acts sent, brain ticks {t['brain_ticks']:,}, transitions "
        f"{t['brain_transitions']:,}, dropped {t['brain_dropped']}, pending "
        f"{t['brain_pending']}, errors {t['errors']}, terminals {t['brain_terminals']}/"
        f"{t['sent_terminals']}, truncations {t['brain_truncations']}/"
        f"{t['sent_truncations']}; {t['ticks_per_s']:,.0f} ticks/s over {t['seconds']:.0f} s"
    )
    print(f"    floor: no error, no lost transition, stats match: {t['stats_match']}")


def _fuzz_part(args, res: dict, port: int) -> None:
    from navbot.serve.fuzz import run_fuzz

    f = run_fuzz(port, args.fuzz, seed=args.seed, max_bytes=65536)
    res["fuzz"] = f
    clean = (
        f["error_replies"] == args.fuzz
        and f["ok_replies"] == f["internal"] == f["hangs"] == f["crashes"] == 0
        and f["state_changed"] == 0
        and f["server_alive"]
    )
    res["floor_fuzz"] = clean
    print(
        f"  fuzz: {f['sent']:,} malformed lines, {f['error_replies']:,} error replies, "
        f"{f['ok_replies']} accepted, {f['internal']} internal, {f['crashes']} crashes, "
        f"{f['hangs']} hangs, {f['state_changed']} state changes ({f['seconds']:.1f} s): "
        f"{'clean' if clean else 'NOT CLEAN'}"
    )


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def run(args) -> int:
    from navbot.io import atomic_write_json
    from navbot.warmup import warmup

    clients = [int(s) for s in str(args.clients).split(",") if s.strip()]
    if args.ticks < args.rounds or args.rounds < 1 or args.bots < 1 or not clients:
        raise ValueError("--ticks must be >= --rounds >= 1, --bots >= 1, --clients non-empty")
    if not 0 <= args.busy_poll_us <= 10_000:
        raise ValueError(f"--busy-poll-us must be in [0, 10000], got {args.busy_poll_us}")
    PRESET["preset"] = args.preset
    parts = {x.strip() for x in str(args.parts).split(",") if x.strip()}
    unknown = parts - {"latency", "batch", "throughput", "floor", "fuzz"}
    if unknown:
        raise ValueError(f"--parts: unknown part(s) {sorted(unknown)}")
    load = _load()
    store = tempfile.mkdtemp(prefix="navbot-bench-serve-")  # the fuzz saves its brain here
    server, port = _start_server(store)
    servers, busy_port = [server], None
    if args.busy_poll_us > 0 and parts & {"latency", "batch"}:
        busy, busy_port = _start_server(store, args.busy_poll_us)
        servers.append(busy)
    busy_row = f"served, busy-poll {args.busy_poll_us:g} us"
    res: dict = {"load_average_start": load, "cores": os.cpu_count(), "preset": args.preset}
    res["placement"] = _place(args.placement, [s.pid for s in servers])
    warmup()  # compiled kernels here too before anything is timed, not their Python twins
    try:
        print(
            f"navbot serve bench: server pid {server.pid} on 127.0.0.1:{port}; "
            f"preset {args.preset}; placement {res['placement']}; "
            f"1-min load average {load:.1f} on {os.cpu_count()} cores"
        )
        if "latency" in parts:
            _latency_part(args, res, port, busy_port, busy_row)
        if "batch" in parts:
            _batch_part(args, res, port, busy_port, busy_row)
        if "throughput" in parts:
            _throughput_part(args, res, port, clients)
        if args.floor_ticks > 0 and "floor" in parts:
            _floor_part(args, res, port)
        if args.fuzz > 0 and "fuzz" in parts:
            _fuzz_part(args, res, port)
    finally:
        for srv in servers:
            srv.terminate()
        for srv in servers:
            srv.wait(60)
        shutil.rmtree(store, ignore_errors=True)
    res["load_average_end"] = _load()
    print(f"  (1-min load average at the end {res['load_average_end']:.1f})")
    if args.json:
        atomic_write_json(args.json, res)
    return 0
