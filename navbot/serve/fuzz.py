"""Malformed requests for ``navbot serve``: the fuzz behind the test and ``navbot bench serve``.

``malformed_lines(n, seed)`` yields ``n`` request lines, each one invalid by construction:
random bytes, truncated JSON, JSON that is no object, objects without a valid op, and
valid requests with exactly one field replaced by a value of the wrong type, shape or
range, an unknown field added, or a required field removed. ``run_fuzz`` sends them to
a server holding a brain, checks that every line gets an error reply in time, and that
the brain's saved state (learner arrays, rng, counters, pending transitions) is
byte-identical before and after.

The version refusal (which closes the connection by design) is tested on its own.
"""

from __future__ import annotations

import hashlib
import json
import time

import numpy as np

__all__ = ["malformed_lines", "run_fuzz", "OBS_SPACE", "ACT_SPACE"]

OBS_SPACE = {"low": [-1.2, -0.07], "high": [0.5, 0.07]}
ACT_SPACE = {"n": 3}
_OBS = [-0.5, 0.0]

_BAD_VECTOR = [
    [0.1],
    [0.1, 0.2, 0.3],
    [],
    ["a", "b"],
    [[0.1, 0.2]],
    [True, False],
    [0.1, None],
    "0.1,0.2",
    {"x": 0.1},
    None,
    7,
    [1e999, 0.0],  # inf after parsing
    [0.1, [0.2]],
]
_BAD_MATRIX = [
    [[0.1]],
    [[0.1, 0.2], [0.3]],
    [],
    [0.1, 0.2],
    [["a", "b"]],
    [[0.1, 1e999]],
    [[True, False]],
    "x",
    None,
    [[0.1, 0.2], None],
]
_BAD_AGENT = [1.5, [1], {"a": 1}, True, "x" * 65, None]
_BAD_FLAG = [0, 1, "true", [True], {}, None]
_BAD_NUMBER = ["1", [1.0], None, True, 1e999, {}]
_BAD_NAME = ["../etc", "", ".hidden", "-x", 5, None, "a" * 65, "a/b", "no such brain"]
_BAD_SPACE = [
    {"low": [0.0], "high": [-1.0]},
    {"n": 0},
    {"n": -1},
    {"n": 3, "extra": 1},
    {"low": [0.0, 0.0], "high": [1.0]},
    {},
    "box",
    None,
    {"low": ["a"], "high": ["b"]},
]
_BAD_CONFIG = [
    {"learner": "nope"},
    {"learner_config": {"tau_s": -1.0}},
    {"unknown": 1},
    5,
    {"learner": "tabular"},  # valid, but not the existing brain's config
    {"out_of_box": "wrap"},
]
_BAD_SEED = [-1, 1.5, "0", True, [0]]


def _templates(name: str, n_batch: int = 3) -> list[tuple[dict, dict]]:
    """(a valid request, {field: pool of bad values}); required fields may be removed."""
    obs_b = [[-0.5 + 0.1 * i, 0.0] for i in range(n_batch)]
    return [
        (
            {"op": "act", "obs": _OBS, "agent": 0, "explore": True},
            {
                "obs": _BAD_VECTOR,
                "agent": _BAD_AGENT,
                "explore": _BAD_FLAG,
                "learn": _BAD_FLAG[:-1],
            },
        ),
        (
            {"op": "reward", "r": -1.0, "agent": 0, "terminal": False},
            {
                "r": _BAD_NUMBER,
                "agent": _BAD_AGENT,
                "terminal": _BAD_FLAG,
                "truncated": _BAD_FLAG,
                "final_obs": _BAD_VECTOR[:-4],
            },
        ),
        (
            {"op": "act_batch", "obs": obs_b, "agents": list(range(n_batch))},
            {
                "obs": _BAD_MATRIX,
                "agents": [[0, 0, 1], [0], "abc", None, [0, 1, 1.5], [0, 1, [2]]],
                "explore": _BAD_FLAG,
            },
        ),
        (
            {"op": "reward_batch", "rewards": [-1.0] * n_batch, "agents": list(range(n_batch))},
            {
                "rewards": _BAD_MATRIX[:3] + [[-1.0, "x", 0.0], [1e999] * n_batch, None],
                "agents": [[0, 0, 1], [0], None, [1.5, 0, 1]],
                "terminal": [[True], 1, "no", [1, 0, 1], None],
                "truncated": [[True, False], 0, None],
            },
        ),
        ({"op": "explain", "obs": _OBS}, {"obs": _BAD_VECTOR}),
        (
            {
                "op": "create",
                "name": name,
                "observation_space": OBS_SPACE,
                "action_space": ACT_SPACE,
            },
            {
                "name": _BAD_NAME[:-1],
                "observation_space": _BAD_SPACE,
                "action_space": _BAD_SPACE,
                "config": _BAD_CONFIG,
                "seed": _BAD_SEED,
                "preset": [5, "no-such-preset", ["a"]],
            },
        ),
        ({"op": "load", "name": name}, {"name": _BAD_NAME}),
        ({"op": "stats"}, {"brain": [5, "not-open", []]}),
        ({"op": "save"}, {"brain": [5, "not-open", []]}),
        ({"op": "close"}, {"brain": [5, "not-open", []]}),
        ({"op": "plan", "args": {}}, {"args": [5, [], "x", {"zzz_no_such_argument": 1}]}),
    ]


_REQUIRED = {
    "act": ("obs",),
    "reward": ("r",),
    "act_batch": ("obs",),
    "reward_batch": ("rewards",),
    "explain": ("obs",),
    "create": ("name", "observation_space", "action_space"),
    "load": ("name",),
}


def malformed_lines(n: int, seed: int = 0, name: str = "fuzzed", max_bytes: int = 4096):
    """``n`` invalid request lines (bytes, newline-terminated); same seed, same lines.

    ``max_bytes`` is the server's line cap: about 1 line in 100 is just longer than it.
    """
    rng = np.random.default_rng(seed)
    templates = _templates(name)
    for _ in range(n):
        kind = rng.random()
        if kind < 0.10:
            data = rng.integers(0, 256, size=int(rng.integers(0, 200)), dtype=np.uint8).tobytes()
            data = data.replace(b"\n", b" ")
        elif kind < 0.20:
            base, _ = templates[int(rng.integers(len(templates)))]
            text = json.dumps(base)
            data = text[: int(rng.integers(1, len(text) - 1))].encode()
        elif kind < 0.27:
            choices = ["5", '"act"', "null", "true", "[]", '[{"op": "act"}]', "1e999", "{}"]
            data = choices[int(rng.integers(len(choices)))].encode()
        elif kind < 0.35:
            choices = [
                {"op": "fly"},
                {"op": 5},
                {"op": None},
                {"obs": _OBS},
                {"op": ["act"]},
                {"op": "ACT", "obs": _OBS},
                {"op": "act ", "obs": _OBS},
            ]
            data = json.dumps(choices[int(rng.integers(len(choices)))]).encode()
        elif kind < 0.36:
            data = b"[" * int(rng.integers(1000, min(max_bytes, 100_000)))
        elif kind < 0.37:
            data = b'{"op": "act", "obs": [' + b"0.1, " * (max_bytes // 5 + 1) + b"0.1]}"
        elif kind < 0.38:
            consts = [b"NaN", b"Infinity", b"-Infinity"]
            data = b'{"op": "act", "obs": [%s, 0.0]}' % consts[int(rng.integers(3))]
        else:
            base, pools = templates[int(rng.integers(len(templates)))]
            msg = dict(base)
            how = rng.random()
            op = msg["op"]
            if how < 0.1:
                msg["zzz_" + str(int(rng.integers(100)))] = 1
            elif how < 0.2 and _REQUIRED.get(op):
                req = _REQUIRED[op]
                del msg[req[int(rng.integers(len(req)))]]
            else:
                field = list(pools)[int(rng.integers(len(pools)))]
                pool = pools[field]
                msg[field] = pool[int(rng.integers(len(pool)))]
            data = json.dumps(msg).encode()
        if b"\n" in data:
            data = data.replace(b"\n", b" ")
        yield data + b"\n"


def _fingerprint(client) -> str:
    """A hash of the brain's saved file: learner arrays, rng, counters, pending."""
    from navbot.io import load_npz

    path = client.request({"op": "save"})["path"]
    arrays = load_npz(path)
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()


def run_fuzz(
    port: int,
    n: int,
    seed: int = 0,
    token: str | None = None,
    chunk: int = 50,
    timeout: float = 10.0,
    max_bytes: int = 4096,
    progress=None,
) -> dict:
    """Send ``n`` malformed lines to a server on ``port`` (started with a --dir store).

    Returns counts: ``sent``, ``replies``, ``error_replies``, ``ok_replies`` (a malformed
    line accepted: a bug), ``internal`` (error replies saying "internal": a bug),
    ``hangs`` (chunks with replies missing after ``timeout``), ``crashes`` (the connection
    died), ``state_changed`` (the brain's saved state differs after the fuzz).
    """
    from navbot.serve.client import Client

    name = "fuzzed"
    c = Client(port=port, token=token, timeout=300)  # the first act may wait for numba
    c.create(name, OBS_SPACE, ACT_SPACE, seed=seed)
    # give the brain some state to protect: a few learned ticks, one pending transition
    for i in range(20):
        c.act([-0.5 + 0.01 * i, 0.001 * i], agent="warm")
        c.reward(-1.0, agent="warm")
    c.act([-0.4, 0.0], agent="warm")
    c.sock.settimeout(timeout)
    before = _fingerprint(c)
    stats0 = c.stats()["brain"]
    out = {
        "sent": 0,
        "replies": 0,
        "error_replies": 0,
        "ok_replies": 0,
        "internal": 0,
        "hangs": 0,
        "crashes": 0,
        "codes": {},
    }
    lines = list(malformed_lines(n, seed, name, max_bytes))
    t0 = time.perf_counter()
    for i in range(0, n, chunk):
        part = lines[i : i + chunk]
        try:
            c.send_raw(b"".join(part))
            out["sent"] += len(part)
            for _ in part:
                reply = c.receive()
                out["replies"] += 1
                if reply.get("ok"):
                    out["ok_replies"] += 1
                else:
                    out["error_replies"] += 1
                    code = reply.get("error", "?")
                    out["codes"][code] = out["codes"].get(code, 0) + 1
                    if code == "internal":
                        out["internal"] += 1
        except TimeoutError:
            out["hangs"] += 1
            c.close()
            c = Client(port=port, token=token, timeout=timeout)
            c.load(name)
        except (ConnectionError, OSError):
            out["crashes"] += 1
            c = Client(port=port, token=token, timeout=timeout)
            c.load(name)
        if progress is not None:
            progress(min(i + chunk, n), n)
    out["seconds"] = time.perf_counter() - t0
    after = _fingerprint(c)
    stats1 = c.stats()["brain"]
    keys = ("cases", "ticks", "transitions", "terminals", "truncations", "dropped", "pending")
    out["state_changed"] = int(before != after or any(stats0[k] != stats1[k] for k in keys))
    c.close()
    try:  # the server is still there
        Client(port=port, token=token, timeout=timeout).close()
        out["server_alive"] = True
    except OSError:
        out["server_alive"] = False
    return out
