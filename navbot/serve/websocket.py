"""The WebSocket transport of ``navbot serve``, for browser games (``--websocket-port``).

Each WebSocket text (or binary) message is one request line, and each reply is one text
message without the newline. Behind the transport it is the TCP protocol: the same
``Connection`` (hello first, the token, size and rate caps, namespaced agents, error
replies that leave the connection usable), on the same event loop and the same brains.
It needs the optional ``websockets`` package (``pip install 'navbot[websocket]'``).
"""

from __future__ import annotations

from navbot.serve.connection import Connection

__all__ = ["start_websocket", "available"]


def available() -> bool:
    """Whether the ``websockets`` package is installed."""
    try:
        import websockets.asyncio.server  # noqa: F401
    except ImportError:
        return False
    return True


class _Transport:
    """What ``Connection`` writes to: reply lines collected until the handler sends them."""

    def __init__(self):
        self.lines: list[bytes] = []
        self.closing = False

    def write(self, data: bytes) -> None:
        self.lines.extend(data.splitlines())

    def close(self) -> None:
        self.closing = True

    def get_extra_info(self, name, default=None):
        return default

    def pause_reading(self) -> None:  # the handler awaits every send: no buffer grows
        pass

    def resume_reading(self) -> None:
        pass


async def start_websocket(server, host: str, port: int):
    """Listen for WebSocket clients of ``server`` (a navbot.serve.Server) on host:port;
    returns the websockets server (``.close()``, ``.sockets``)."""
    try:
        from websockets.asyncio.server import serve
    except ImportError:
        raise ValueError(
            "--websocket-port needs the websockets package: pip install 'navbot[websocket]'"
        ) from None

    async def handler(ws) -> None:
        conn = Connection(server)
        transport = _Transport()
        conn.connection_made(transport)
        try:
            async for message in ws:
                data = message.encode() if isinstance(message, str) else message
                conn.data_received(data + b"\n")
                lines, transport.lines = transport.lines, []
                for line in lines:
                    await ws.send(line.decode())
                if transport.closing:
                    break
        finally:
            conn.connection_lost(None)

    cap = server.config.max_message_bytes
    # a message over the cap closes the WebSocket (code 1009): frames are not lines
    return await serve(handler, host, port, max_size=cap, compression=None)
