"""``navbot serve``: host NavBrains for game engines over a local JSON-lines TCP protocol."""

from __future__ import annotations

import os

from navbot.commands.common import nonnegative_int, positive_int

BUSY_POLL_US = 200.0  # measured: docs/notes/issue-15.md (session 3)


def register(sub) -> None:
    p = sub.add_parser(
        "serve",
        help="serve NavBrains to any game engine (JSON lines over TCP; see docs/readme/serve.md)",
    )
    p.add_argument("--host", default="127.0.0.1", help="bind address; off loopback needs a token")
    p.add_argument("--port", type=nonnegative_int, default=7878, help="TCP port (0: any free)")
    p.add_argument(
        "--token",
        default=None,
        help="shared secret each hello must carry (default: $NAVBOT_TOKEN if set)",
    )
    p.add_argument("--dir", default=None, help="folder to save brains in and restart from")
    p.add_argument(
        "--autosave", type=float, default=60.0, help="seconds between autosaves (0: off)"
    )
    p.add_argument("--max-message-bytes", type=positive_int, default=1 << 20)
    p.add_argument("--max-rate", type=float, default=50_000.0, help="requests/s per connection")
    p.add_argument("--burst", type=positive_int, default=50_000, help="token bucket size")
    p.add_argument("--max-brains", type=positive_int, default=64)
    p.add_argument(
        "--max-plan-seconds", type=float, default=0.05, help="cap of one plan's max_seconds"
    )
    p.add_argument(
        "--max-plan-updates", type=positive_int, default=10_000, help="cap of its max_updates"
    )
    p.add_argument(
        "--websocket-port",
        type=nonnegative_int,
        default=None,
        help="also serve WebSocket clients (browser games) on this port; needs the "
        "websockets package (pip install 'navbot[websocket]')",
    )
    p.add_argument(
        "--busy-poll-us",
        type=float,
        default=BUSY_POLL_US,
        help="microseconds to poll without blocking after a request, so that the next one "
        "finds the server awake (0: block at once; see docs/protocol.md)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from navbot.serve import ServeConfig
    from navbot.serve import run as serve

    config = ServeConfig(
        host=args.host,
        port=args.port,
        token=args.token or os.environ.get("NAVBOT_TOKEN") or None,
        store=args.dir,
        autosave=args.autosave,
        max_message_bytes=args.max_message_bytes,
        max_rate=args.max_rate,
        burst=args.burst,
        max_brains=args.max_brains,
        max_plan_seconds=args.max_plan_seconds,
        max_plan_updates=args.max_plan_updates,
        busy_poll=args.busy_poll_us / 1e6,
        websocket_port=args.websocket_port,
    )
    return serve(config, log=lambda text: print(text, flush=True))
