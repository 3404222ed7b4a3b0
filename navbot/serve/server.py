"""The asyncio server behind ``navbot serve``: named NavBrains shared by many connections.

One event-loop thread owns every brain, and every request is handled to the end before
the next one, so a brain never sees two calls at once (NavBrain is not thread-safe) and
replies leave in request order (clients may pipeline). Each connection's agent ids are
namespaced: agent ``3`` of connection 7 is the brain's agent ``7 * 2**32 + 3`` (and
``"bob"`` is ``"7/sbob"``; navbot.serve.tick._brain_id), so two game
instances never share a pending transition. When a connection drops (or sends
``close``), its agents' pending transitions are dropped as truncations without
``final_obs`` (NavBrain counts them in ``dropped``) and counted in ``abandoned``.
A refused request changes no brain. Line framing and the size and rate limits are in
``navbot.serve.connection``, the settings in ``navbot.serve.config``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hmac
import sys
import time
from pathlib import Path

import navbot.serve.protocol as P
from navbot.brain import NavBrain
from navbot.serve.config import ServeConfig
from navbot.serve.connection import Connection
from navbot.serve.protocol import ProtocolError
from navbot.serve.tick import TickOps
from navbot.serve.websocket import start_websocket

__all__ = ["Server"]


class _Hosted:
    """A live brain: who uses it, whether it changed since the last save."""

    def __init__(self, name: str, brain: NavBrain, source: str):
        self.name, self.brain, self.source = name, brain, source
        self.dirty = source == "new"
        self.connections: set[int] = set()
        self.abandoned = 0
        self.saves = 0


_CREATE = frozenset(
    {"op", "id", "name", "observation_space", "action_space", "config", "preset", "seed"}
)
_NAME_ONLY = frozenset({"op", "id", "name"})
_BRAIN_ONLY = frozenset({"op", "id", "brain"})
_EXPLAIN = frozenset({"op", "id", "brain", "obs"})
_PLAN = frozenset({"op", "id", "brain", "args"})
_HELLO = frozenset({"op", "id", "v", "token", "client"})


class Server(TickOps):
    """Hosts named NavBrains for many connections; see the module docstring."""

    def __init__(self, config: ServeConfig | None = None, log=None):
        self.config = config if config is not None else ServeConfig()
        self.log = log or (lambda text: print(text, file=sys.stderr, flush=True))
        self.brains: dict[str, _Hosted] = {}
        self._conns: dict[int, Connection] = {}
        self._cid = 0
        self.requests = 0
        self.errors = 0
        self.internal_errors = 0
        self.connections_total = 0
        self._server = None
        self._autosave_task = None
        self._ws = None
        self.port = None
        self.websocket_port = None
        if self.config.store is not None:
            Path(self.config.store).mkdir(parents=True, exist_ok=True)
        self._handlers = {
            "hello": self._hello,
            "create": self._create,
            "load": self._load,
            "act": self._act,
            "reward": self._reward,
            "reward_act": self._reward_act,
            "act_batch": self._act_batch,
            "reward_batch": self._reward_batch,
            "plan": self._plan,
            "explain": self._explain,
            "stats": self._stats,
            "save": self._save,
            "close": self._close,
        }

    # -- lifecycle ----------------------------------------------------------------------
    async def start(self) -> None:
        _warm_kernels()  # before listening: no client's first act waits for numba
        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(
            lambda: Connection(self), self.config.host, self.config.port, reuse_address=True
        )
        self.port = self._server.sockets[0].getsockname()[1]
        if self.config.websocket_port is not None:
            self._ws = await start_websocket(self, self.config.host, self.config.websocket_port)
            self.websocket_port = self._ws.sockets[0].getsockname()[1]
        if self.config.store is not None and self.config.autosave > 0:
            self._autosave_task = asyncio.ensure_future(self._autosave_loop())

    async def stop(self) -> int:
        """Stop listening, save every changed brain, close the connections."""
        if self._autosave_task is not None:
            self._autosave_task.cancel()
        if self._server is not None:
            self._server.close()
        if self._ws is not None:
            self._ws.close()
        saved = self.save_all()
        for conn in list(self._conns.values()):
            conn.transport.close()
        await asyncio.sleep(0)
        if self._ws is not None:
            try:
                await asyncio.wait_for(self._ws.wait_closed(), 5)
            except TimeoutError:  # a client that does not answer the closing handshake
                pass
        return saved

    async def _autosave_loop(self) -> None:
        while True:
            await asyncio.sleep(self.config.autosave)
            try:
                self.save_all()
            except OSError as exc:  # a full disk must not kill the server; retry next time
                self.log(f"navbot serve: autosave failed: {exc}")

    def save_all(self) -> int:
        """Save every brain changed since its last save; returns how many were written."""
        if self.config.store is None:
            return 0
        n = 0
        for hosted in self.brains.values():
            if hosted.dirty:
                self._write(hosted)
                n += 1
        return n

    def _path(self, name: str) -> Path:
        return Path(self.config.store) / f"{name}.npz"

    def _write(self, hosted: _Hosted) -> Path:
        path = self._path(hosted.name)
        hosted.brain.save(path)  # atomic: a kill mid-save keeps the previous file
        hosted.dirty = False
        hosted.saves += 1
        return path

    def _next_cid(self) -> int:
        self._cid += 1
        self.connections_total += 1
        return self._cid

    # -- dispatch -----------------------------------------------------------------------
    def _handle(self, conn: Connection, msg: dict) -> dict | bytes:
        """The reply to ``msg``: a dict, or a reply line already encoded."""
        op = msg["op"]
        if not conn.greeted and op != "hello":
            code = "unauthorized" if self.config.token else "hello_required"
            if code == "unauthorized":
                raise ProtocolError(code, "the first request must be hello with the token")
            raise ProtocolError(code, f"send hello (v {P.PROTOCOL_VERSION}) before {op!r:.40}")
        handler = self._handlers.get(op)
        if handler is None:
            raise ProtocolError("unknown_op", f"unknown op {op!r:.40}; the ops are {list(P.OPS)}")
        return handler(conn, msg)

    def _hosted(self, conn: Connection, msg: dict) -> _Hosted:
        name = msg.get("brain")
        if name is None:
            if conn.current is None:
                raise ProtocolError("no_brain", "no brain open on this connection: create or load")
            return conn.current
        hosted = conn.brains.get(name) if isinstance(name, str) else None
        if hosted is None:
            raise ProtocolError("no_brain", f"brain {name!r:.80} is not open on this connection")
        return hosted

    def _hello(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _HELLO, ("v",))
        P.check_version(msg["v"])
        token = self.config.token
        if token:
            given = msg.get("token")
            if not isinstance(given, str) or not hmac.compare_digest(
                given.encode(), token.encode()
            ):
                raise ProtocolError("unauthorized", "hello: missing or wrong token")
        conn.greeted = True
        c = self.config
        return {
            "ok": True,
            "v": P.PROTOCOL_VERSION,
            "server": "navbot serve",
            "connection": conn.cid,
            "limits": {
                "max_message_bytes": c.max_message_bytes,
                "max_rate": c.max_rate,
                "burst": c.burst,
                "max_agents": c.max_agents,
            },
        }

    def _attach(self, conn: Connection, hosted: _Hosted) -> None:
        conn.brains[hosted.name] = hosted
        conn.keys.setdefault(hosted.name, set())
        conn.current = hosted
        hosted.connections.add(conn.cid)

    def _detach(self, conn: Connection, hosted: _Hosted) -> int:
        """Drop this connection's pending transitions on ``hosted``; returns how many."""
        keys = conn.keys.pop(hosted.name, set())
        conn.brains.pop(hosted.name, None)
        if conn.current is hosted:
            conn.current = None
        hosted.connections.discard(conn.cid)
        pending = set(hosted.brain.pending_agents())
        n = 0
        for key in keys:
            if key in pending:
                # a truncation without final_obs: the transition is dropped, never learned
                hosted.brain.reward(0.0, truncated=True, agent_id=key)
                n += 1
        if n:
            hosted.abandoned += n
            hosted.dirty = True
        return n

    def _host(self, name: str, brain: NavBrain, source: str) -> _Hosted:
        if len(self.brains) >= self.config.max_brains:
            raise ProtocolError("limit", f"the server holds {self.config.max_brains} brains")
        hosted = _Hosted(name, brain, source)
        if source == "saved":  # pending transitions of connections from before the restart
            for key in brain.pending_agents():
                brain.reward(0.0, truncated=True, agent_id=key)
                hosted.abandoned += 1
        self.brains[name] = hosted
        return hosted

    def _load_saved(self, name: str) -> NavBrain | None:
        if self.config.store is None:
            return None
        path = self._path(name)
        if not path.exists():
            return None
        try:
            return NavBrain.load(path)
        except (OSError, ValueError) as exc:
            raise ProtocolError("bad_value", f"saved brain {name!r}: {exc}") from None

    def _create(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _CREATE, ("name", "observation_space", "action_space"))
        name = P.brain_name(msg["name"])
        config = P.optional_dict(msg.get("config"), "config")
        preset = msg.get("preset")
        seed = msg.get("seed", 0)
        if seed.__class__ is not int or seed < 0:
            raise ProtocolError("bad_request", f"seed must be an integer >= 0, got {seed!r:.40}")
        for field in ("observation_space", "action_space"):
            if not isinstance(msg[field], dict):
                raise ProtocolError("bad_request", f"{field} must be an object like {{'n': 3}}")
        if preset is not None and not isinstance(preset, str):
            raise ProtocolError("bad_request", f"preset must be a string, got {preset!r:.40}")
        try:  # build it first: validates spaces and config; used when the name is new
            fresh = NavBrain(
                msg["observation_space"], msg["action_space"], config or None, seed, preset=preset
            )
        except ValueError as exc:
            raise ProtocolError("bad_value", f"create {name}: {exc}") from None
        hosted = self.brains.get(name)
        source = "live"
        if hosted is None:
            saved = self._load_saved(name)
            if saved is not None:
                _check_same(name, saved, fresh, bool(config) or preset is not None)
                hosted = self._host(name, saved, "saved")
                source = "saved"
            else:
                hosted = self._host(name, fresh, "new")
                source = "new"
        else:
            _check_same(name, hosted.brain, fresh, bool(config) or preset is not None)
        self._attach(conn, hosted)
        return {"ok": True, "brain": name, "source": source, **_spaces(hosted.brain)}

    def _load(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _NAME_ONLY, ("name",))
        name = P.brain_name(msg["name"])
        hosted = self.brains.get(name)
        source = "live"
        if hosted is None:
            brain = self._load_saved(name)
            if brain is None:
                where = f"in {self.config.store}" if self.config.store else "(no --dir)"
                raise ProtocolError("no_brain", f"no live or saved brain {name!r} {where}")
            hosted = self._host(name, brain, "saved")
            source = "saved"
        self._attach(conn, hosted)
        return {"ok": True, "brain": name, "source": source, **_spaces(hosted.brain)}

    def _plan(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _PLAN)
        hosted = self._hosted(conn, msg)
        plan = getattr(hosted.brain, "plan", None)
        if plan is None:
            raise ProtocolError(
                "unsupported", "this navbot's NavBrain has no plan(); nothing was changed"
            )
        args = P.optional_dict(msg.get("args"), "args")
        P.check_fields({"op": "plan", **args}, frozenset({"op", "max_updates", "max_seconds"}))
        cap = self.config.max_plan_seconds
        mu, ms = args.get("max_updates"), args.get("max_seconds")
        if mu is not None and (mu.__class__ is not int or mu < 0):
            raise ProtocolError("bad_request", f"max_updates must be an int >= 0, got {mu!r:.40}")
        if mu is not None and mu > self.config.max_plan_updates:
            raise ProtocolError(
                "bad_value",
                f"max_updates must be <= {self.config.max_plan_updates} (--max-plan-updates)",
            )
        if ms is not None:
            ms = P.number(ms, "max_seconds")
            if not 0 <= ms <= cap:
                raise ProtocolError(
                    "bad_value", f"max_seconds must be in [0, {cap:g}] (--max-plan-seconds)"
                )
        if mu is None and ms is None:
            raise ProtocolError("bad_request", "plan needs max_updates or max_seconds")
        # one thread serves every client: both caps bound how long a plan blocks the others
        try:
            done = plan(max_updates=mu, max_seconds=None if ms is None else float(ms))
        except ValueError as exc:
            raise ProtocolError("bad_value", f"plan: {exc}") from None
        if done:
            hosted.dirty = True
        return {"ok": True, "plan": P.jsonable(_plain(done))}

    def _explain(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _EXPLAIN, ("obs",))
        hosted = self._hosted(conn, msg)
        obs = P.vector(msg["obs"], "obs")
        try:
            out = hosted.brain.explain(obs)
        except ValueError as exc:
            raise ProtocolError("bad_value", f"explain: {exc}") from None
        return {"ok": True, "explain": P.jsonable(out)}

    def _stats(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _BRAIN_ONLY)
        reply = {
            "ok": True,
            "server": {
                "brains": sorted(self.brains),
                "connections": len(self._conns),
                "connections_total": self.connections_total,
                "requests": self.requests,
                "errors": self.errors,
                "internal_errors": self.internal_errors,
                "cpu_seconds": time.process_time(),
            },
            "connection": {
                "id": conn.cid,
                "requests": conn.requests,
                "errors": conn.errors,
                "brains": sorted(conn.brains),
            },
        }
        if conn.current is not None or "brain" in msg:
            hosted = self._hosted(conn, msg)
            st = P.jsonable(hosted.brain.stats())
            st["abandoned"] = hosted.abandoned
            st["connections"] = len(hosted.connections)
            st["saves"] = hosted.saves
            st["name"] = hosted.name
            reply["brain"] = st
            reply["connection"]["agents"] = len(conn.keys.get(hosted.name, ()))
        return reply

    def _save(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _BRAIN_ONLY)
        hosted = self._hosted(conn, msg)
        if self.config.store is None:
            raise ProtocolError("no_store", "the server was started without --dir")
        try:
            path = self._write(hosted)
        except OSError as exc:
            raise ProtocolError("internal", f"save failed: {exc}") from None
        return {"ok": True, "path": str(path)}

    def _close(self, conn: Connection, msg: dict) -> dict:
        P.check_fields(msg, _BRAIN_ONLY)
        hosted = self._hosted(conn, msg)
        n = self._detach(conn, hosted)
        return {"ok": True, "abandoned": n}


def _warm_kernels() -> None:
    """Compile (or load from the disk cache) the learners' kernels, where navbot can."""
    try:
        from navbot.warmup import warmup
    except ImportError:
        return
    warmup(background=False)


def _spaces(brain: NavBrain) -> dict:
    return {
        "observation_space": brain.observation_space.to_dict(),
        "action_space": brain.action_space.to_dict(),
    }


def _check_same(name: str, brain: NavBrain, fresh: NavBrain, check_config: bool) -> None:
    """An existing brain may be shared only by a create with the same spaces (and config)."""
    if _spaces(brain) != _spaces(fresh):
        raise ProtocolError("exists", f"brain {name!r} exists with other spaces: {_spaces(brain)}")
    if check_config and (
        brain.config.learner != fresh.config.learner
        or dataclasses.asdict(brain.learner.config) != dataclasses.asdict(fresh.learner.config)
        or brain.config.out_of_box != fresh.config.out_of_box
    ):
        raise ProtocolError(
            "exists",
            f"brain {name!r} exists with another config: {brain.config.learner} "
            f"{dataclasses.asdict(brain.learner.config)}",
        )


def _plain(result):
    if dataclasses.is_dataclass(result) and not isinstance(result, type):
        return dataclasses.asdict(result)
    return result
