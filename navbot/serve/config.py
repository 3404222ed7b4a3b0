"""``ServeConfig``: what ``navbot serve`` binds, caps and saves (one-line docs per field)."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

import numpy as np

__all__ = ["ServeConfig", "is_loopback"]


@dataclass
class ServeConfig:
    host: str = "127.0.0.1"
    """address to bind; anything but loopback requires a token"""
    port: int = 7878
    """TCP port; 0 picks a free one (printed at start)"""
    token: str | None = None
    """shared secret every hello must carry; required off loopback"""
    store: str | None = None
    """folder of saved brains (<name>.npz); None: no saving, no restart"""
    autosave: float = 60.0
    """seconds between autosaves of changed brains (0: only on save and on shutdown)"""
    max_message_bytes: int = 1 << 20
    """longest accepted request line, in bytes"""
    max_rate: float = 50_000.0
    """requests per second per connection (token bucket refill rate)"""
    burst: int = 50_000
    """requests a connection may send at once above max_rate"""
    max_brains: int = 64
    """live brains at most"""
    max_agents: int = 100_000
    """distinct agent ids per connection and brain"""
    max_plan_seconds: float = 0.05
    """largest max_seconds of one plan request (every client waits meanwhile)"""
    max_plan_updates: int = 10_000
    """largest max_updates of one plan request"""
    websocket_port: int | None = None
    """also serve WebSocket clients on this port (0: any free one; None: TCP only)"""
    busy_poll: float = 0.0
    """seconds the loop polls without blocking after a request (navbot serve: 200 us)"""

    def __post_init__(self) -> None:
        for name in ("port", "websocket_port"):
            v = getattr(self, name)
            if name == "websocket_port" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 65535:
                raise ValueError(f"serve {name} must be an integer in 0..65535, got {v!r}")
        for name in ("autosave", "max_rate", "max_plan_seconds", "busy_poll"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
                raise ValueError(f"serve {name} must be a finite number >= 0, got {v!r}")
        if self.busy_poll > 0.01:
            raise ValueError(f"serve busy_poll must be at most 0.01 s, got {self.busy_poll!r}")
        if self.max_rate <= 0:
            raise ValueError(f"serve max_rate must be > 0, got {self.max_rate!r}")
        for name in ("max_message_bytes", "burst", "max_brains", "max_agents", "max_plan_updates"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"serve {name} must be an integer >= 1, got {v!r}")
        if self.token is not None and (not isinstance(self.token, str) or len(self.token) < 8):
            raise ValueError("serve token must be a string of at least 8 characters")
        if not is_loopback(self.host) and not self.token:
            raise ValueError(
                f"serve host {self.host!r} is not a loopback address: a token is required "
                "(--token or NAVBOT_TOKEN), or bind 127.0.0.1"
            )


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
