"""``navbot serve``: NavBrain over a local JSON-lines TCP protocol, for any game engine.

``Server`` hosts named brains for many connections; ``Client`` is a small blocking Python
client; ``protocol`` holds the version, the error codes and the field checks;
``run`` serves until SIGTERM/SIGINT, autosaving. Clients for Godot and JavaScript live in
``clients/`` of the repository. The protocol is documented in docs/readme/serve.md.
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
