"""A small blocking Python client of ``navbot serve`` (one socket, request/reply in order).

    with Client(port=7878) as c:
        c.create("bot", {"low": [-1.2, -0.07], "high": [0.5, 0.07]}, {"n": 3})
        a = c.act([-0.5, 0.0])
        c.reward(-1.0)

``send``/``receive`` pipeline: several requests go out in one write and their replies
come back in order (one round trip for a reward and the next act).
"""

from __future__ import annotations

import json
import os
import selectors
import socket
import time

import numpy as np

from navbot.serve.protocol import PROTOCOL_VERSION

__all__ = ["Client", "ServeError"]

_yield = getattr(os, "sched_yield", lambda: None)


class ServeError(ValueError):
    """An error reply: ``code`` is one of navbot.serve.protocol.ERRORS."""

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code


def _default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serializable: {x!r}")


class Client:
    """Connects and says hello; every method sends one request and waits for its reply."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 7878,
        token: str | None = None,
        timeout: float | None = 30.0,
        version: str = PROTOCOL_VERSION,
        busy_poll: float = 0.0,
    ):
        if not isinstance(busy_poll, int | float) or not 0 <= busy_poll <= 0.01:
            raise ValueError(f"busy_poll must be in [0, 0.01] seconds, got {busy_poll!r}")
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.busy_poll = float(busy_poll)
        self._buf = b""
        self._dec = json.JSONDecoder().decode
        self._poll = selectors.DefaultSelector() if busy_poll > 0 else None
        if self._poll is not None:
            self._poll.register(self.sock, selectors.EVENT_READ)
        self._enc = json.JSONEncoder(separators=(",", ":"), default=_default).encode
        hello = {"op": "hello", "v": version, "client": "navbot.serve.Client"}
        if token is not None:
            hello["token"] = token
        self.hello = self.request(hello)

    # -- raw messages ---------------------------------------------------------------------
    def send(self, msg: dict) -> None:
        self.sock.sendall(self._enc(msg).encode() + b"\n")

    def send_many(self, msgs) -> None:
        self.sock.sendall(b"".join(self._enc(m).encode() + b"\n" for m in msgs))

    def send_raw(self, data: bytes) -> None:
        self.sock.sendall(data)

    def receive(self) -> dict:
        """The next reply, as a dict (errors are not raised here). With ``busy_poll``, the
        socket is polled without blocking that many seconds first (navbot.serve.busy_poll
        says why)."""
        buf = self._buf
        end = None
        while True:
            nl = buf.find(b"\n")
            if nl >= 0:
                self._buf = buf[nl + 1 :]
                return self._dec(buf[:nl].decode())
            if end is None and self.busy_poll > 0:
                end = time.monotonic() + self.busy_poll
            if end is not None and time.monotonic() < end:
                if not self._poll.select(0):  # recv itself would wait out the timeout first
                    _yield()
                    continue
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                self._buf = buf
                raise ConnectionError("navbot serve closed the connection")
            buf += chunk

    def request(self, msg: dict) -> dict:
        """Send ``msg``, wait for its reply; an error reply raises ServeError."""
        self.send(msg)
        return self.check(self.receive())

    @staticmethod
    def check(reply: dict) -> dict:
        if not reply.get("ok"):
            raise ServeError(reply.get("error", "?"), reply.get("message", ""))
        return reply

    # -- the ops --------------------------------------------------------------------------
    def create(self, name, observation_space, action_space, config=None, seed=0, preset=None):
        msg = {
            "op": "create",
            "name": name,
            "observation_space": _space(observation_space),
            "action_space": _space(action_space),
            "seed": seed,
        }
        if config is not None:
            msg["config"] = config
        if preset is not None:
            msg["preset"] = preset
        return self.request(msg)

    def load(self, name: str) -> dict:
        return self.request({"op": "load", "name": name})

    def act(self, obs, agent=0, explore=True, learn=None):
        msg = {"op": "act", "obs": obs, "agent": agent}
        if explore is not True:
            msg["explore"] = explore
        if learn is not None:
            msg["learn"] = learn
        return self.request(msg)["action"]

    def reward(self, r, agent=0, terminal=False, truncated=False, final_obs=None) -> None:
        self.request(_rewarded({"op": "reward", "agent": agent}, r, terminal, truncated, final_obs))

    def reward_act(self, r, obs, agent=0, terminal=False, truncated=False, final_obs=None):
        """reward ``r`` for the agent's last action, then act on ``obs``: one round trip and
        one message a tick. ``r=None``: act only (the agent's first tick)."""
        msg = {"op": "reward_act", "obs": obs, "agent": agent}
        return self.request(_rewarded(msg, r, terminal, truncated, final_obs))["action"]

    def act_batch(self, obs, agents=None, explore=True, learn=None) -> list:
        msg = {"op": "act_batch", "obs": obs, "explore": explore}
        if agents is not None:
            msg["agents"] = agents
        if learn is not None:
            msg["learn"] = learn
        return self.request(msg)["actions"]

    def reward_batch(self, rewards, agents=None, terminal=False, truncated=False, final_obs=None):
        msg = {"op": "reward_batch", "rewards": rewards, "terminal": terminal}
        if truncated is not False:
            msg["truncated"] = truncated
        if agents is not None:
            msg["agents"] = agents
        if final_obs is not None:
            msg["final_obs"] = final_obs
        self.request(msg)

    def explain(self, obs) -> dict:
        return self.request({"op": "explain", "obs": obs})["explain"]

    def plan(self, **args):
        return self.request({"op": "plan", "args": args})["plan"]

    def stats(self) -> dict:
        return self.request({"op": "stats"})

    def save(self) -> str:
        return self.request({"op": "save"})["path"]

    def close_brain(self) -> int:
        return self.request({"op": "close"})["abandoned"]

    def close(self) -> None:
        if self._poll is not None:
            self._poll.close()
            self._poll = None
        try:
            self.sock.close()
        except OSError:
            pass

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _space(desc) -> dict:
    if isinstance(desc, dict):
        return desc
    from navbot.brain import as_space

    d = as_space(desc).to_dict()
    return d


def _rewarded(msg: dict, r, terminal: bool, truncated: bool, final_obs) -> dict:
    """``msg`` with a reward's fields (``r`` None: none of them)."""
    if r is not None:
        msg["r"] = r
    if terminal:
        msg["terminal"] = True
    if truncated:
        msg["truncated"] = True
    if final_obs is not None:
        msg["final_obs"] = final_obs
    return msg
