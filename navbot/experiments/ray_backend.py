"""``RayBackend``: run the harness's plain tasks as Ray tasks, on this machine or a cluster.

Ray is an optional extra (``pip install 'navbot[ray]'``); it is imported only when a
``RayBackend`` is built. Without an address the backend starts a local Ray with ``workers``
CPUs (0: every core) and shuts it down on ``close()``; with ``address`` (or the environment
variable ``RAY_ADDRESS``) it joins that cluster and ships the ``navbot`` package to its
workers. If Ray is already initialized in this process (a test fixture, a notebook) it is
used as it is and left running.

Each task is one Ray task (1 CPU). Retries are counted here, not by Ray: a task that raises,
or whose worker or node dies, is resubmitted at most ``retries`` times, then reported as a
failed ``TaskResult`` whose ``error`` says why; the other tasks go on. (Ray's own
``max_retries`` would retry worker deaths without telling us how many attempts were made,
and apart from the exception budget; one counter keeps "at most retries + 1 attempts" true.)

Running tasks report progress to a small actor (no CPU) that the driver polls; each attempt
first reports 0.0 (running), and waits for that report to arrive, so a task is always seen
running before its result is.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from navbot.experiments.backends import Backend, TaskFn, TaskResult

__all__ = ["RayBackend", "RayUnavailableError"]

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
#: object store of a local Ray: small, since results are fetched and dropped as they arrive
_LOCAL_OBJECT_STORE_BYTES = 128 * 1024**2


class RayUnavailableError(ImportError, ValueError):
    """Ray is not installed (a ValueError too, so the CLI reports it as a usage error)."""


def _import_ray():
    try:
        import ray
    except ImportError:
        raise RayUnavailableError(
            "backend 'ray' needs Ray, which is not installed: pip install 'navbot[ray]'"
        ) from None
    return ray


class _ProgressBoard:
    """Collects ``(task_id, fraction)`` reports of running tasks until the driver polls."""

    def __init__(self) -> None:
        self.fractions: dict[str, float] = {}

    def report(self, task_id: str, fraction: float) -> None:
        self.fractions[task_id] = fraction

    def take(self) -> dict[str, float]:
        out, self.fractions = self.fractions, {}
        return out


class _BoardReporter:
    """``report(fraction)`` inside a Ray task: fire-and-forget, at most twice a second."""

    def __init__(self, board, task_id: str, min_interval: float = 0.5):
        self.board, self.task_id, self.min_interval = board, task_id, min_interval
        self._last = -1e9

    def __call__(self, fraction: float) -> None:
        now = time.monotonic()
        if fraction not in (0.0, 1.0) and now - self._last < self.min_interval:
            return
        self._last = now
        try:
            self.board.report.remote(self.task_id, float(fraction))
        except Exception:  # progress is best effort; never fail a task over it
            pass


def _run_one(fn: TaskFn, task_id: str, task: dict, board) -> dict:
    import ray

    try:  # wait for "running" to be on the board: it then precedes the task's result
        ray.get(board.report.remote(task_id, 0.0), timeout=10)
    except Exception:  # progress is best effort
        pass
    return fn(task, _BoardReporter(board, task_id))


class RayBackend(Backend):
    """Tasks as Ray tasks: a local Ray of ``workers`` CPUs, or the cluster at ``address``."""

    def __init__(
        self,
        fn: TaskFn,
        workers: int = 2,
        retries: int = 1,
        address: str | None = None,
        poll_seconds: float = 0.5,
    ):
        super().__init__(fn, retries)
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 0:
            raise ValueError(f"workers must be an integer >= 0, got {workers!r}")
        if address is not None and (not isinstance(address, str) or not address.strip()):
            raise ValueError(f"address must be a non-empty string, got {address!r}")
        if not poll_seconds > 0:
            raise ValueError(f"poll_seconds must be > 0, got {poll_seconds!r}")
        self.ray = _import_ray()
        self.workers = workers
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self.poll_seconds = float(poll_seconds)
        self._pending: list[tuple[str, dict]] = []
        self._ids: set[str] = set()
        self._owns_ray = False
        self._board = None
        self._remote = None
        self._start()

    # -- set-up ---------------------------------------------------------------------------
    def _start(self) -> None:
        ray = self.ray
        if not ray.is_initialized():
            common = {
                "include_dashboard": False,
                "log_to_driver": False,
                "logging_level": "WARNING",
            }
            if self.address:
                import navbot

                # the workers of a cluster import this checkout's navbot, not whatever the
                # nodes have installed (numpy, numba, ... must be installed there)
                pkg = str(Path(navbot.__file__).parent)
                env = {"py_modules": [pkg], "excludes": ["__pycache__", "*.nbi", "*.nbc"]}
                try:
                    ray.init(address=self.address, runtime_env=env, **common)
                except ConnectionError as exc:  # e.g. no cluster at that address
                    msg = f"cannot join the Ray cluster at {self.address!r}: {exc}"
                    raise ValueError(msg) from None
            else:
                ray.init(
                    address="local",  # a new Ray, even if `ray start` left one running here
                    num_cpus=self.workers or os.cpu_count() or 1,
                    object_store_memory=_LOCAL_OBJECT_STORE_BYTES,
                    **common,
                )
            self._owns_ray = True
        self._board = ray.remote(num_cpus=0)(_ProgressBoard).remote()
        # retries are ours (see the module docstring): Ray must not retry on its own
        self._remote = ray.remote(num_cpus=1, max_retries=0, retry_exceptions=False)(_run_one)

    # -- the Backend interface ---------------------------------------------------------------
    def submit(self, task_id: str, task: dict) -> None:
        if task_id in self._ids:
            raise ValueError(f"duplicate task id {task_id!r}")
        self._ids.add(task_id)
        self._pending.append((task_id, task))

    def results(
        self, on_progress: Callable[[str, float], None] | None = None
    ) -> Iterator[TaskResult]:
        ray = self.ray
        attempts: dict[str, int] = {}
        running: dict = {}  # ObjectRef -> (task_id, task)
        finished: set[str] = set()  # a late progress report must not revive these
        fn_ref = ray.put(self.fn)

        def launch(task_id: str, task: dict) -> None:
            attempts[task_id] = attempts.get(task_id, 0) + 1
            running[self._remote.remote(fn_ref, task_id, task, self._board)] = (task_id, task)

        for task_id, task in self._pending:
            launch(task_id, task)
        self._pending.clear()
        while running:
            ready, _ = ray.wait(list(running), num_returns=1, timeout=self.poll_seconds)
            if ready:  # take every result that is already there, not just the first
                ready, _ = ray.wait(list(running), num_returns=len(running), timeout=0)
            self._poll(on_progress, finished)
            for ref in ready:
                task_id, task = running.pop(ref)
                try:
                    value = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    if attempts[task_id] <= self.retries:
                        launch(task_id, task)
                    else:
                        finished.add(task_id)
                        yield TaskResult(
                            task_id, task, False, None, _describe(exc), attempts[task_id]
                        )
                else:
                    finished.add(task_id)
                    yield TaskResult(task_id, task, True, value, None, attempts[task_id])
                del ref  # the object store may free the result now
        self._poll(on_progress, finished)

    def _poll(self, on_progress, finished: set[str]) -> None:
        if on_progress is None:
            return
        try:
            fractions = self.ray.get(self._board.take.remote(), timeout=10)
        except Exception:  # a lost progress actor must not stop the results
            return
        for task_id, f in fractions.items():
            if task_id not in finished:
                on_progress(task_id, f)

    def close(self) -> None:
        ray = self.ray
        if self._board is not None:
            try:
                ray.kill(self._board)
            except Exception:
                pass
            self._board = None
        if self._owns_ray and ray.is_initialized():
            ray.shutdown()
        self._owns_ray = False


def _describe(exc: Exception) -> str:
    """A failed attempt's error text: the remote traceback, or what killed the worker."""
    text = _ANSI.sub("", str(exc)).strip()
    if isinstance(exc, _import_ray().exceptions.RayTaskError):
        return f"Traceback (in a Ray worker):\n{text}"
    return f"{type(exc).__name__}: {text}"
