"""``navbot serve``: NavBrain over a local JSON-lines protocol (TCP, and WebSocket for
browser games), for any game engine.

``Server`` hosts named brains for many connections (``config``: ServeConfig;
``connection``: line framing and limits; ``tick``: the tick ops; ``websocket``: the
WebSocket transport; ``busy_poll``: the busy-polling event loop); ``Client`` is a small
blocking Python client; ``protocol`` holds the version, the error codes and the field
checks; ``run`` serves until SIGTERM/SIGINT, autosaving. Clients for Godot and JavaScript
live in ``clients/`` of the repository. The protocol is docs/protocol.md.
"""

from __future__ import annotations

from navbot.serve.client import Client, ServeError
from navbot.serve.config import ServeConfig
from navbot.serve.protocol import PROTOCOL_VERSION
from navbot.serve.run import ServerThread, run
from navbot.serve.server import Server

__all__ = [
    "Server",
    "ServeConfig",
    "Client",
    "ServeError",
    "PROTOCOL_VERSION",
    "run",
    "ServerThread",
]
