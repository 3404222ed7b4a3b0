"""navbot serve: the protocol, sharing, limits, autosave and the fuzz of malformed lines."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from navbot.brain import NavBrain
from navbot.serve import PROTOCOL_VERSION, Client, ServeConfig, ServeError, ServerThread
from navbot.serve.fuzz import ACT_SPACE, OBS_SPACE, malformed_lines, run_fuzz
from navbot.worlds import MountainCar

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def served(tmp_path):
    with ServerThread(ServeConfig(port=0, store=str(tmp_path / "store"), autosave=0)) as st:
        yield st


def _client(st, **kw) -> Client:
    # generous: the first act may wait for numba to compile the learner on a loaded machine
    return Client(port=st.port, timeout=300, **kw)


def _state(st, name: str) -> dict:
    """Everything a request could change in a brain: learner arrays, counters, pending."""

    def grab(server):
        b = server.brains[name].brain
        arrays = {k: np.array(v, copy=True) for k, v in b.learner.get_state().items()}
        return arrays, dict(b.stats()), sorted(map(str, b.pending_agents()))

    arrays, stats, pending = st.call(grab)
    stats.pop("learner_stats")
    return {"arrays": arrays, "stats": stats, "pending": pending}


def _same(a: dict, b: dict) -> bool:
    return (
        a["stats"] == b["stats"]
        and a["pending"] == b["pending"]
        and a["arrays"].keys() == b["arrays"].keys()
        and all(np.array_equal(a["arrays"][k], b["arrays"][k]) for k in a["arrays"])
    )


def _same_ticks(act, reward, local, ticks: int, episode: int, seed: int, between=None):
    """Tick a served brain beside the in-process ``local`` on Mountain-Car: ``act(obs)``
    and ``reward(r, terminal, truncated, final_obs)`` take lists; every action must match."""
    world = MountainCar(max_episode_steps=episode)
    obs, _ = world.reset(seed=seed)
    for t in range(ticks):
        if between is not None:
            between(t)
        a = act(obs.tolist())
        assert a == local.act(obs)
        obs2, r, term, trunc, _ = world.step(a)
        fo = obs2.tolist() if trunc else None
        reward(r, term, trunc, fo)
        local.reward(r, terminal=term, truncated=trunc, final_obs=fo)
        obs = world.reset()[0] if term or trunc else obs2


def _client_reward(c):
    return lambda r, term, trunc, fo: c.reward(r, terminal=term, truncated=trunc, final_obs=fo)


def test_hello_first_and_version_refusal(served):
    s = socket.create_connection(("127.0.0.1", served.port), timeout=10)
    f = s.makefile("rwb")
    f.write(b'{"op": "stats"}\n')
    f.flush()
    assert json.loads(f.readline())["error"] == "hello_required"
    f.write(b'{"op": "hello", "v": "2.0"}\n')
    f.flush()
    reply = json.loads(f.readline())
    assert reply["error"] == "version" and "2.0" in reply["message"]
    assert PROTOCOL_VERSION in reply["message"]
    assert f.readline() == b""  # refused: the server closed the connection
    s.close()
    c = _client(served, version="1.7")  # another minor version of the same major is served
    assert c.hello["v"] == PROTOCOL_VERSION
    c.close()


def test_served_brain_matches_in_process_brain(served):
    """Same seed, same calls: the served brain acts and learns exactly as NavBrain does."""
    c = _client(served)
    cfg = {"learner_config": {"tau_s": 0.1, "delta_s": 0.03}}
    assert c.create("mc", OBS_SPACE, ACT_SPACE, config=cfg, seed=3)["source"] == "new"
    local = NavBrain(OBS_SPACE, ACT_SPACE, config=cfg, seed=3)
    _same_ticks(c.act, _client_reward(c), local, 400, episode=100, seed=0)
    rng = np.random.default_rng(1)
    X = rng.uniform([-1.2, -0.07], [0.5, 0.07], size=(8, 2))
    A = c.act_batch(X.tolist(), agents=[f"b{i}" for i in range(8)])
    assert A == local.act_batch(X, agent_ids=[f"b{i}" for i in range(8)]).tolist()
    term = [bool(i % 2) for i in range(8)]
    c.reward_batch([-1.0] * 8, agents=[f"b{i}" for i in range(8)], terminal=term)
    local.reward_batch(
        np.full(8, -1.0), agent_ids=[f"b{i}" for i in range(8)], terminal=np.array(term)
    )
    greedy = c.act_batch(X.tolist(), explore=False)
    assert greedy == local.act_batch(X, explore=False).tolist()
    ex = c.explain([-0.5, 0.01])
    assert np.allclose(ex["q"], local.explain([-0.5, 0.01])["q"])
    st = c.stats()["brain"]
    ls = local.stats()
    for k in ("cases", "ticks", "transitions", "terminals", "truncations", "dropped", "pending"):
        assert st[k] == ls[k], k


def test_reward_act_is_reward_then_act_and_refuses_atomically(served):
    """reward_act (protocol 1.1) learns exactly as reward + act; a refused one changes
    nothing, not even the reward part."""
    c = _client(served)
    c.create("ra", OBS_SPACE, ACT_SPACE, seed=4)
    local = NavBrain(OBS_SPACE, ACT_SPACE, seed=4)
    world = MountainCar(max_episode_steps=60)
    obs, _ = world.reset(seed=2)
    a = c.reward_act(None, obs.tolist())
    assert a == local.act(obs)
    for _ in range(150):
        obs2, r, term, trunc, _ = world.step(a)
        fo = obs2.tolist() if trunc else None
        obs = world.reset()[0] if term or trunc else obs2
        a = c.reward_act(r, obs.tolist(), terminal=term, truncated=trunc, final_obs=fo)
        local.reward(r, terminal=term, truncated=trunc, final_obs=obs2 if trunc else None)
        assert a == local.act(obs)
    before = _state(served, "ra")
    for msg, code in (
        ({"r": -1.0, "obs": [0.1]}, "bad_value"),  # the act part would refuse: no reward
        ({"r": -1.0, "obs": [0.1, "x"]}, "bad_request"),
        ({"r": 1e300, "obs": [0.1, 0.0]}, "bad_value"),  # the brain refuses the reward
        ({"terminal": True, "obs": [0.1, 0.0]}, "bad_request"),  # terminal without r
        ({"r": -1.0, "obs": [0.1, 0.0], "explore": 1}, "bad_request"),
        ({"r": -1.0, "obs": [0.1, 0.0], "agent": "nobody"}, "bad_value"),
    ):
        with pytest.raises(ServeError, match=code):
            c.request({"op": "reward_act", **msg})
    assert _same(before, _state(served, "ra"))
    c.close()


def test_busy_poll_server_and_client_act_as_blocking_ones():
    """A busy-polling server and client (navbot.serve.busy_poll) give the same actions as
    in-process NavBrain, also for a request after the polling window has run out."""
    with ServerThread(ServeConfig(port=0, busy_poll=0.0005)) as st:
        c = _client(st, busy_poll=0.0005)
        c.create("bp", OBS_SPACE, ACT_SPACE, seed=5)
        local = NavBrain(OBS_SPACE, ACT_SPACE, seed=5)

        def pause(t):
            if t % 30 == 29:
                time.sleep(0.005)  # past both windows: both sides block, then wake

        _same_ticks(c.act, _client_reward(c), local, 60, episode=50, seed=1, between=pause)
        assert c.stats()["brain"]["transitions"] == local.stats()["transitions"]
        c.close()
    for bad in (-1.0, 0.5, float("nan")):
        with pytest.raises(ValueError, match="busy_poll"):
            ServeConfig(busy_poll=bad)
    with pytest.raises(ValueError, match="busy_poll"):
        Client(port=1, busy_poll=1.0)


def test_busy_poll_selector_returns_events_and_honours_timeouts():
    import selectors

    from navbot.serve.busy_poll import BusyPollSelector

    a, b = socket.socketpair()
    sel = BusyPollSelector(0.001)
    sel.register(a, selectors.EVENT_READ)
    assert sel.select(0.002) == []  # nothing to read: returns after the timeout
    b.send(b"x")
    assert [key.fileobj for key, _ in sel.select(None)] == [a]
    a.recv(1)
    assert sel.select(0) == []
    sel.close()
    a.close()
    b.close()


def test_websocket_transport_speaks_the_same_protocol():
    """--websocket-port: one request per message, one reply per message, the same checks,
    brains shared with TCP clients, and a dropped client's pending transition abandoned."""
    ws_client = pytest.importorskip("websockets.sync.client")
    with ServerThread(ServeConfig(port=0, websocket_port=0)) as st:
        url = f"ws://127.0.0.1:{st.server.websocket_port}"
        with ws_client.connect(url) as ws:

            def call(msg) -> dict:
                ws.send(msg if isinstance(msg, str) else json.dumps(msg))
                return json.loads(ws.recv(timeout=30))

            assert call({"op": "act", "obs": [0.0, 0.0]})["error"] == "hello_required"
            assert call({"op": "hello", "v": "1.0"})["ok"]
            create = {"op": "create", "name": "w", "seed": 2}
            create |= {"observation_space": OBS_SPACE, "action_space": ACT_SPACE}
            assert call(create)["source"] == "new"
            local = NavBrain(OBS_SPACE, ACT_SPACE, seed=2)

            def reward(r, term, trunc, fo):
                msg = {"op": "reward", "r": r, "terminal": term, "truncated": trunc}
                if fo is not None:
                    msg["final_obs"] = fo
                assert call(msg)["ok"]

            act = lambda o: call({"op": "act", "obs": o})["action"]  # noqa: E731
            _same_ticks(act, reward, local, 60, episode=40, seed=0)
            assert call("{not json")["error"] == "malformed"
            assert call({"op": "act", "obs": [1.0, "x"]})["error"] == "bad_request"
            ws.send('{"op":"stats","id":1}\n{"op":"stats","id":2}')  # two lines, two replies
            replies = [json.loads(ws.recv(timeout=30)) for _ in range(2)]
            assert [x["id"] for x in replies] == [1, 2]
            assert replies[0]["brain"]["transitions"] == local.stats()["transitions"]
            assert call({"op": "act", "obs": [-0.5, 0.0]})["ok"]  # left pending
            before = _state(st, "w")
            codes = set()
            for line in malformed_lines(300, seed=3, name="w"):  # as binary messages
                ws.send(line[:-1])
                reply = json.loads(ws.recv(timeout=30))
                assert not reply["ok"] and reply["error"] != "internal", reply
                codes.add(reply["error"])
            assert {"malformed", "bad_request"} <= codes
            assert _same(before, _state(st, "w"))
        tcp = _client(st)
        tcp.load("w")
        for _ in range(100):
            if tcp.stats()["brain"]["abandoned"] == 1:
                break
            time.sleep(0.02)
        assert tcp.stats()["brain"]["abandoned"] == 1
    for bad in (-1, 70000, True, "80"):
        with pytest.raises(ValueError, match="websocket_port"):
            ServeConfig(websocket_port=bad)


def test_connections_share_a_brain_with_namespaced_agents(served):
    """Two game instances both use agent 0: their transitions never mix."""
    a, b = _client(served), _client(served)
    a.create("shared", OBS_SPACE, ACT_SPACE, seed=5)
    assert b.create("shared", OBS_SPACE, ACT_SPACE)["source"] == "live"
    local = NavBrain(OBS_SPACE, ACT_SPACE, seed=5)
    for t in range(50):
        oa, ob = [-0.5 + 0.01 * t, 0.0], [0.2 - 0.01 * t, 0.01]
        assert a.act(oa) == local.act(oa, agent_id="a")
        assert b.act(ob) == local.act(ob, agent_id="b")
        a.reward(-1.0)
        b.reward(-2.0)
        local.reward(-1.0, agent_id="a")
        local.reward(-2.0, agent_id="b")
    st = a.stats()["brain"]
    assert st["pending"] == 2 and st["connections"] == 2
    assert st["transitions"] == local.stats()["transitions"] == 98
    with pytest.raises(ServeError, match="exists"):
        b.create("shared", {"low": [0.0], "high": [1.0]}, ACT_SPACE)


def test_dropped_client_pending_transitions_are_dropped_and_counted(served):
    a, b = _client(served), _client(served)
    a.create("d", OBS_SPACE, ACT_SPACE)
    b.load("d")
    for i in range(3):
        b.act([-0.5, 0.0], agent=i)
    a.act([-0.5, 0.0])
    before = a.stats()["brain"]
    assert before["pending"] == 4
    b.close()  # the socket drops without a word
    deadline = time.monotonic() + 30
    while (st := a.stats()["brain"])["connections"] != 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert st["abandoned"] == 3 and st["pending"] == 1
    assert st["dropped"] == before["dropped"] + 3 and st["transitions"] == before["transitions"]
    assert a.close_brain() == 1  # close drops this connection's one pending transition
    assert a.create("d", OBS_SPACE, ACT_SPACE)["source"] == "live"
    assert a.stats()["brain"]["abandoned"] == 4


def test_bad_requests_get_errors_and_change_nothing(served):
    c = _client(served)
    c.create("b", OBS_SPACE, ACT_SPACE)
    c.act([-0.5, 0.0])
    c.reward(-1.0)
    c.act([-0.4, 0.0])
    before = _state(served, "b")
    bad = [
        (b"{not json\n", "malformed"),
        (b"[1, 2]\n", "malformed"),
        (b"\xff\xfe\n", "malformed"),
        (b'{"op": "fly"}\n', "unknown_op"),
        (b'{"op": "act"}\n', "bad_request"),
        (b'{"op": "act", "obs": [0.1]}\n', "bad_value"),
        (b'{"op": "act", "obs": [NaN, 0.0]}\n', "malformed"),
        (b'{"op": "act", "obs": [1e999, 0.0]}\n', "bad_request"),
        (b'{"op": "act", "obs": [true, 0.0]}\n', "bad_request"),
        (b'{"op": "act", "obs": [0.1, 0.0], "agent": 1.5}\n', "bad_request"),
        (b'{"op": "act", "obs": [0.1, 0.0], "speed": 2}\n', "bad_request"),
        (b'{"op": "reward", "r": "x"}\n', "bad_request"),
        (b'{"op": "reward", "r": -1, "agent": 9}\n', "bad_value"),
        (b'{"op": "act_batch", "obs": [[0.1, 0.0], [0.2, 0.0]], "agents": [1, 1]}\n', "bad_value"),
        (b'{"op": "reward_batch", "rewards": [-1.0], "agents": [7]}\n', "bad_value"),
        (
            b'{"op": "create", "name": "../x", "observation_space": {}, "action_space": {}}\n',
            "bad_request",
        ),
        (b'{"op": "load", "name": "nothing-here"}\n', "no_brain"),
        (b'{"op": "stats", "brain": "other"}\n', "no_brain"),
    ]
    for line, code in bad:
        c.send_raw(line)
        reply = c.receive()
        assert reply["ok"] is False and reply["error"] == code, (line, reply)
    c.send_raw(b'{"op": "act", "obs": [1], "id": 42}\n')
    assert c.receive()["id"] == 42
    assert _same(before, _state(served, "b"))
    c.reward(-1.0)  # the connection is still usable and the pending act still there
    assert c.stats()["server"]["internal_errors"] == 0


def test_plan_and_preset(served):
    c = _client(served)
    c.create("p", OBS_SPACE, ACT_SPACE, preset="planning")
    for t in range(40):
        c.act([-0.5 + 0.01 * t, 0.0])
        c.reward(-1.0)
    before = _state(served, "p")
    for args, code in [
        ({}, "bad_request"),
        ({"max_updates": -1}, "bad_request"),
        ({"max_updates": 1.5}, "bad_request"),
        ({"max_seconds": 60.0}, "bad_value"),  # past --max-plan-seconds: refused
        ({"max_updates": 10**6}, "bad_value"),  # past --max-plan-updates
        ({"max_updates": 5, "depth": 2}, "bad_request"),
    ]:
        with pytest.raises(ServeError, match=code):
            c.plan(**args)
    assert _same(before, _state(served, "p"))
    local = NavBrain(OBS_SPACE, ACT_SPACE, preset="planning")
    for t in range(40):
        local.act([-0.5 + 0.01 * t, 0.0])
        local.reward(-1.0)
    done = c.plan(max_updates=25)
    assert done == local.plan(max_updates=25) > 0
    assert np.array_equal(c.explain([-0.3, 0.0])["q"], local.explain([-0.3, 0.0])["q"])
    with pytest.raises(ServeError, match="exists"):  # same name, another preset
        c.create("p", OBS_SPACE, ACT_SPACE, preset="model-free")
    with pytest.raises(ServeError, match="bad_value"):
        c.create("q", OBS_SPACE, ACT_SPACE, preset="no-such-preset")


def test_message_size_and_rate_caps(tmp_path):
    cfg = ServeConfig(port=0, max_message_bytes=256, max_rate=50.0, burst=10)
    with ServerThread(cfg) as st:
        c = _client(st)
        c.create("cap", OBS_SPACE, ACT_SPACE)
        big = b'{"op": "explain", "obs": [' + b"0.1, " * 100 + b"0.1]}\n"
        c.send_raw(big[:100])  # an over-long line arriving in pieces
        c.send_raw(big[100:] + b'{"op": "stats"}\n')
        assert c.receive()["error"] == "too_large"
        assert c.receive()["ok"] is True
        c.send_many([{"op": "stats"}] * 30)
        codes = [c.receive().get("error") for _ in range(30)]
        assert "rate_limited" in codes and None in codes
        time.sleep(0.2)  # the bucket refills: the connection is usable again
        assert c.stats()["ok"] is True


def test_token_required_off_loopback_and_checked():
    with pytest.raises(ValueError, match="token"):
        ServeConfig(host="0.0.0.0")
    with ServerThread(ServeConfig(port=0, token="s3cret-token")) as st:
        with pytest.raises((ServeError, ConnectionError), match="unauthorized|closed"):
            _client(st)
        with pytest.raises(ServeError, match="unauthorized"):
            _client(st, token="wrong-token!")
        c = _client(st, token="s3cret-token")
        c.create("t", OBS_SPACE, ACT_SPACE)
        assert c.stats()["ok"]


def test_cli_refuses_public_host_without_token():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("NAVBOT_TOKEN", None)
    p = subprocess.run(
        [sys.executable, "-m", "navbot", "serve", "--host", "0.0.0.0", "--port", "0"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert p.returncode == 2 and "token" in p.stderr


def _spawn(store: Path, autosave: float) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "navbot", "serve", "--port", "0", "--dir", str(store)]
    p = subprocess.Popen(
        [*cmd, "--autosave", str(autosave)], stdout=subprocess.PIPE, text=True, env=env
    )
    line = p.stdout.readline()
    assert "listening on" in line, line
    return p, int(line.split("listening on ")[1].split()[0].rsplit(":", 1)[1])


def test_autosave_kill_and_sigterm_restart_from_last_save(tmp_path):
    store = tmp_path / "store"
    p, port = _spawn(store, autosave=0.2)
    try:
        c = Client(port=port, timeout=300)
        c.create("car", OBS_SPACE, ACT_SPACE, seed=1)
        for t in range(30):
            c.act([-0.5 + 0.01 * t, 0.0])
            c.reward(-1.0)
        saves0 = c.stats()["brain"]["saves"]
        deadline = time.monotonic() + 30  # wait for an autosave after the last tick
        while c.stats()["brain"]["saves"] <= saves0 and time.monotonic() < deadline:
            time.sleep(0.02)
        saved = c.stats()["brain"]
        q_saved = c.explain([-0.3, 0.0])["q"]
        p.send_signal(signal.SIGKILL)  # no chance to save: the last autosave is what is left
        p.wait(30)
    finally:
        p.kill()
    p, port = _spawn(store, autosave=0)
    try:
        c = Client(port=port, timeout=300)
        assert c.create("car", OBS_SPACE, ACT_SPACE)["source"] == "saved"
        st = c.stats()["brain"]
        assert st["ticks"] == saved["ticks"] == 30 and st["transitions"] == saved["transitions"]
        assert st["pending"] == 0 and st["abandoned"] == 1  # the dead connection's pending act
        assert c.explain([-0.3, 0.0])["q"] == q_saved
        for t in range(5):
            c.act([0.1, 0.01 * t])
            c.reward(-1.0)
        ticks = c.stats()["brain"]["ticks"]
        p.send_signal(signal.SIGTERM)  # saves on the way out
        assert p.wait(60) == 0
    finally:
        p.kill()
    saved = NavBrain.load(store / "car.npz").stats()
    # saved before the connections closed: the live client's last act is still pending
    assert saved["ticks"] == ticks == 35 and saved["pending"] == 1


def test_fuzz_10000_malformed_lines(tmp_path):
    cfg = ServeConfig(port=0, store=str(tmp_path), autosave=0, max_message_bytes=4096)
    with ServerThread(cfg) as st:
        out = run_fuzz(st.port, 10_000, seed=0, max_bytes=4096)
        internal = st.call(lambda s: s.internal_errors)
    assert out["replies"] == out["error_replies"] == 10_000, out
    assert out["ok_replies"] == out["internal"] == internal == 0
    assert out["hangs"] == out["crashes"] == out["state_changed"] == 0
    assert out["server_alive"]
    assert len(out["codes"]) >= 6  # the lines reach many different checks
