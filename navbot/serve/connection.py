"""One client connection of ``navbot serve``: line framing, size and rate limits, replies.

Every complete line of a chunk is handled in turn by the server, and all their replies go
out in one write. A line longer than ``max_message_bytes`` is refused and skipped up to its
newline; requests beyond ``max_rate`` a second (token bucket of ``burst``) are refused with
``rate_limited``; both leave the connection usable.
"""

from __future__ import annotations

import asyncio
import socket
import sys
import time
import traceback

import numpy as np

import navbot.serve.protocol as P
from navbot.serve.protocol import ProtocolError

__all__ = ["Connection"]


class Connection(asyncio.Protocol):
    """One client connection: line framing, limits, and its namespaced agents."""

    def __init__(self, server):
        self.server = server
        self.cid = server._next_cid()
        self.buf = bytearray()
        self.skipping = False  # inside an over-long line: drop bytes up to its newline
        self.greeted = False
        self.brains: dict = {}  # brain name -> the server's hosted brain, open here
        self.current = None  # the hosted brain act/reward use when they name none
        self.keys: dict[str, set] = {}  # brain name -> namespaced agent ids used
        self.tokens = float(server.config.burst)
        self.last = time.monotonic()
        self.requests = 0
        self.errors = 0
        self.transport = None
        self.closed = False

    # -- asyncio callbacks --------------------------------------------------------------
    def connection_made(self, transport) -> None:
        self.transport = transport
        sock = transport.get_extra_info("socket")
        if sock is not None:
            try:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:
                pass
        self.server._conns[self.cid] = self

    def connection_lost(self, exc) -> None:
        self.closed = True
        self.server._conns.pop(self.cid, None)
        for hosted in list(self.brains.values()):
            self.server._detach(self, hosted)

    def pause_writing(self) -> None:  # the client does not read: stop reading from it
        self.transport.pause_reading()

    def resume_writing(self) -> None:
        self.transport.resume_reading()

    def data_received(self, data: bytes) -> None:
        out = []
        buf = self.buf
        cap = self.server.config.max_message_bytes
        start = 0
        while True:
            nl = data.find(b"\n", start)
            if nl < 0:
                break
            if self.skipping:
                self.skipping = False
                buf.clear()
            elif buf:
                buf += data[start:nl]
                line = bytes(buf)
                buf.clear()
                out.append(self._line(line, cap))
            else:
                out.append(self._line(data[start:nl], cap))
            start = nl + 1
            if self.closed:
                break
        if not self.closed and start < len(data):
            if not self.skipping:
                buf += data[start:]
                if len(buf) > cap:
                    buf.clear()
                    self.skipping = True
                    out.append(self._error(None, "too_large", f"line longer than {cap} bytes"))
        if out:
            self.transport.write(b"".join(out))
        if self.closed:
            self.transport.close()

    # -- one request --------------------------------------------------------------------
    def _line(self, line: bytes, cap: int) -> bytes:
        self.requests += 1
        self.server.requests += 1
        if len(line) > cap:
            return self._error(None, "too_large", f"line of {len(line)} bytes > {cap}")
        now = time.monotonic()
        rate = self.server.config.max_rate
        self.tokens = min(self.server.config.burst, self.tokens + (now - self.last) * rate)
        self.last = now
        if self.tokens < 1.0:
            return self._error(
                None, "rate_limited", f"more than {rate:g} requests/s; retry in {1 / rate:.6f}s"
            )
        self.tokens -= 1.0
        if line.endswith(b"\r"):
            line = line[:-1]
        if not line.strip():
            return self._error(None, "malformed", "empty line")
        msg = None
        try:
            msg = P.decode_request(line)
            reply = self.server._handle(self, msg)
        except ProtocolError as exc:
            rid = msg.get("id") if msg is not None else None
            if exc.code in ("version", "unauthorized"):
                self.closed = True  # refused: the reply goes out, then the connection closes
            return self._error(rid, exc.code, exc.message)
        except Exception as exc:  # a bug: say so, keep serving
            self.server.internal_errors += 1
            traceback.print_exc(file=sys.stderr)
            rid = msg.get("id") if isinstance(msg, dict) else None
            return self._error(rid, "internal", f"{type(exc).__name__}: {exc}"[:300])
        if reply.__class__ is bytes:  # a reply line the handler encoded (no id to echo)
            return reply
        rid = msg.get("id")
        if rid is not None:
            reply["id"] = _scalar_id(rid)
        try:
            return P.encode(reply)
        except (TypeError, ValueError) as exc:  # non-finite numbers in a reply
            self.server.internal_errors += 1
            return self._error(rid, "internal", f"reply not encodable: {exc}"[:300])

    def _error(self, rid, code: str, message: str) -> bytes:
        self.errors += 1
        self.server.errors += 1
        reply = {"ok": False, "error": code, "message": message}
        if rid is not None:
            reply["id"] = _scalar_id(rid)
        return P.encode(reply)


def _scalar_id(rid):
    if (
        rid is None
        or isinstance(rid, bool | int | str)
        or (isinstance(rid, float) and np.isfinite(rid))
    ):
        return rid
    return str(rid)[:64]
