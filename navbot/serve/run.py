"""Serve until SIGTERM or SIGINT: autosave every ``autosave`` seconds, save on the way out.

A kill -9 loses at most the last autosave interval: saves are atomic, and a restarted
server loads ``<store>/<name>.npz`` when a client creates or loads that name.
"""

from __future__ import annotations

import asyncio
import signal

from navbot.serve.busy_poll import new_event_loop
from navbot.serve.config import ServeConfig
from navbot.serve.protocol import PROTOCOL_VERSION
from navbot.serve.server import Server

__all__ = ["run", "ServerThread"]


async def _main(config: ServeConfig, ready, log) -> int:
    server = Server(config, log=log)
    await server.start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            loop.add_signal_handler(sig, stop.set)
        except (NotImplementedError, RuntimeError):  # not the main thread, or no signals
            pass
    ready(server)
    await stop.wait()
    saved = await server.stop()
    log(f"navbot serve: stopped; saved {saved} brain(s)")
    return 0


def run(config: ServeConfig, ready=None, log=print) -> int:
    """Serve ``config`` until a signal; ``ready(server)`` is called once listening."""

    def announce(server: Server) -> None:
        store = config.store or "nowhere (no --dir)"
        ws = f", WebSocket on port {server.websocket_port}" if server.websocket_port else ""
        log(
            f"navbot serve: listening on {config.host}:{server.port} "
            f"(protocol {PROTOCOL_VERSION}, saving to {store}, autosave {config.autosave:g}s{ws})"
        )
        if ready is not None:
            ready(server)

    with asyncio.Runner(loop_factory=lambda: new_event_loop(config.busy_poll)) as runner:
        return runner.run(_main(config, announce, log))


class ServerThread:
    """A Server on its own event loop in a daemon thread (tests, embedding in a Python app).

    ``with ServerThread(ServeConfig(port=0)) as st: Client(port=st.port)``; leaving the block
    stops it like SIGTERM does (changed brains are saved). It busy-polls only when
    ``config.busy_poll`` says so (default 0): its polling would compete with the game's
    threads for the GIL.
    """

    def __init__(self, config: ServeConfig):
        import threading

        self.config = config
        self.server: Server | None = None
        self._loop = new_event_loop(config.busy_poll)
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True, name="navbot-serve")
        self._thread.start()
        self._ready.wait(900)  # the kernel warm-up may compile
        if self._error is not None:
            raise self._error
        self.port = self.server.port

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self.server = Server(self.config, log=lambda text: None)
            self._loop.run_until_complete(self.server.start())
        except BaseException as exc:  # surfaced in the constructor
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        self._loop.run_forever()

    def call(self, fn):
        """Run ``fn(server)`` on the server's loop and return its result."""
        import concurrent.futures

        fut: concurrent.futures.Future = concurrent.futures.Future()

        def go():
            try:
                fut.set_result(fn(self.server))
            except BaseException as exc:
                fut.set_exception(exc)

        self._loop.call_soon_threadsafe(go)
        return fut.result(30)

    def stop(self) -> int:
        if not self._thread.is_alive():
            return 0
        saved = asyncio.run_coroutine_threadsafe(self.server.stop(), self._loop).result(30)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(30)
        return saved

    def __enter__(self) -> ServerThread:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
