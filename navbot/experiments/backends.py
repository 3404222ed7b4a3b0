"""Execution backends: run plain task descriptions, stream results back as they complete.

A task is plain data (a JSON-able dict: scenario, learner name, config, seed, ...) and is
executed by a top-level function ``fn(task, report) -> dict`` that the backend is built
with; ``report(fraction)`` lets a running task say how far it is (0..1). A backend:

- ``submit(task_id, task)`` queues a task;
- ``results(on_progress=None)`` yields a ``TaskResult`` per task as each completes (in
  completion order), after at most ``retries`` re-runs of a task that raised; a failure is
  reported for that task alone, the others go on;
- ``close()`` releases workers (backends are context managers).

``LocalBackend`` runs tasks on a process pool of the local cores (``workers=0``: in this
process, serially). Add another backend (e.g. Ray) to ``BACKENDS`` with the same interface.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue as queue_mod
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

__all__ = ["TaskResult", "Backend", "LocalBackend", "BACKENDS", "make_backend"]

TaskFn = Callable[[dict, Callable[[float], None]], dict]


@dataclass
class TaskResult:
    """The outcome of one task: ``value`` when ``ok``, else ``error`` (a traceback)."""

    task_id: str
    task: dict
    ok: bool
    value: dict | None
    error: str | None
    attempts: int


class Backend(ABC):
    """Submit plain tasks, then iterate their results as they complete."""

    def __init__(self, fn: TaskFn, retries: int = 1):
        if not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries must be an integer >= 0, got {retries!r}")
        self.fn = fn
        self.retries = retries

    @abstractmethod
    def submit(self, task_id: str, task: dict) -> None: ...

    @abstractmethod
    def results(
        self, on_progress: Callable[[str, float], None] | None = None
    ) -> Iterator[TaskResult]:
        """Yield one ``TaskResult`` per submitted task, as each completes."""

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_PROGRESS_QUEUE = None  # set in each pool worker by _init_worker


class _QueueReporter:
    """``report(fraction)`` inside a pool worker: forwards to the parent through the queue
    the worker was started with."""

    def __init__(self, task_id: str):
        self.task_id = task_id

    def __call__(self, fraction: float) -> None:
        try:
            _PROGRESS_QUEUE.put_nowait((self.task_id, float(fraction)))
        except Exception:  # progress is best effort; never fail a task over it
            pass


def _init_worker(parent: int, q) -> None:
    global _PROGRESS_QUEUE
    _PROGRESS_QUEUE = q
    # One BLAS thread per worker: the pool already uses every core.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")

    # A killed parent would leave the worker running its task: exit when it goes.
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _call(fn: TaskFn, task: dict, task_id: str) -> dict:
    return fn(task, _QueueReporter(task_id))


class LocalBackend(Backend):
    """A process pool on this machine (default 2 workers); ``workers=0`` runs in-process."""

    def __init__(self, fn: TaskFn, workers: int = 2, retries: int = 1):
        super().__init__(fn, retries)
        if not isinstance(workers, int) or workers < 0:
            raise ValueError(f"workers must be an integer >= 0, got {workers!r}")
        self.workers = workers
        self._pending: list[tuple[str, dict]] = []
        self._pool: ProcessPoolExecutor | None = None
        self._queue = None

    def submit(self, task_id: str, task: dict) -> None:
        if any(tid == task_id for tid, _ in self._pending):
            raise ValueError(f"duplicate task id {task_id!r}")
        self._pending.append((task_id, task))

    # -- serial ----------------------------------------------------------------------
    def _serial(self, on_progress) -> Iterator[TaskResult]:
        while self._pending:
            task_id, task = self._pending.pop(0)

            def report(f: float, task_id: str = task_id) -> None:
                if on_progress is not None:
                    on_progress(task_id, f)

            for attempt in range(1, self.retries + 2):
                try:
                    value = self.fn(task, report)
                except Exception:
                    err = traceback.format_exc()
                    if attempt <= self.retries:
                        continue
                    yield TaskResult(task_id, task, False, None, err, attempt)
                else:
                    yield TaskResult(task_id, task, True, value, None, attempt)
                break

    # -- pool ------------------------------------------------------------------------
    def _new_pool(self) -> ProcessPoolExecutor:
        ctx = mp.get_context("spawn")  # no forked copies of the parent's threads or state
        return ProcessPoolExecutor(
            self.workers,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(os.getpid(), self._queue),
        )

    def _pool_results(self, on_progress) -> Iterator[TaskResult]:
        if self._queue is None:  # handed to workers at start-up (no manager process)
            self._queue = mp.get_context("spawn").Queue()
        self._pool = self._new_pool()
        attempts: dict[str, int] = {}
        running: dict[Future, tuple[str, dict]] = {}

        def launch(task_id: str, task: dict) -> None:
            attempts[task_id] = attempts.get(task_id, 0) + 1
            fut = self._pool.submit(_call, self.fn, task, task_id)
            running[fut] = (task_id, task)

        for task_id, task in self._pending:
            launch(task_id, task)
        self._pending.clear()
        while running:
            done, _ = wait(list(running), timeout=0.5, return_when=FIRST_COMPLETED)
            self._drain(on_progress)
            broken = False
            for fut in done:
                task_id, task = running.pop(fut)
                try:
                    value = fut.result()
                except BrokenProcessPool:
                    broken = True
                    err = "worker process died (BrokenProcessPool)"
                    if attempts[task_id] <= self.retries:
                        self._pending.append((task_id, task))
                    else:
                        yield TaskResult(task_id, task, False, None, err, attempts[task_id])
                except Exception:
                    err = traceback.format_exc()
                    if attempts[task_id] <= self.retries:
                        launch(task_id, task)
                    else:
                        yield TaskResult(task_id, task, False, None, err, attempts[task_id])
                else:
                    yield TaskResult(task_id, task, True, value, None, attempts[task_id])
            if broken:  # every running future of a broken pool fails; restart the pool
                for fut, (task_id, task) in list(running.items()):
                    running.pop(fut)
                    if attempts[task_id] <= self.retries:
                        self._pending.append((task_id, task))
                    else:
                        err = "worker process died (BrokenProcessPool)"
                        yield TaskResult(task_id, task, False, None, err, attempts[task_id])
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                for task_id, task in self._pending:
                    launch(task_id, task)
                self._pending.clear()
        self._drain(on_progress, timeout=0.2)  # late reports still in the workers' feeders

    def _drain(self, on_progress, timeout: float = 0.0) -> None:
        while True:
            try:
                if timeout > 0:
                    task_id, f = self._queue.get(timeout=timeout)
                else:
                    task_id, f = self._queue.get_nowait()
            except (queue_mod.Empty, EOFError, OSError):
                return
            if on_progress is not None:
                on_progress(task_id, f)

    def results(self, on_progress=None) -> Iterator[TaskResult]:
        if self.workers == 0:
            yield from self._serial(on_progress)
        else:
            yield from self._pool_results(on_progress)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._queue is not None:
            self._queue.close()
            self._queue = None


#: backend name -> class; each takes ``(fn, workers=..., retries=...)``.
#: backend name -> its class, or "module:Class" imported when first built (Ray is optional)
BACKENDS: dict[str, type[Backend] | str] = {
    "local": LocalBackend,
    "ray": "navbot.experiments.ray_backend:RayBackend",
}


def make_backend(name: str, fn: TaskFn, workers: int = 2, retries: int = 1) -> Backend:
    """Build backend ``name``; unknown names raise a ValueError listing the known."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; expected one of {sorted(BACKENDS)}")
    cls = BACKENDS[name]
    if isinstance(cls, str):
        import importlib

        module, attr = cls.split(":")
        cls = getattr(importlib.import_module(module), attr)
    return cls(fn, workers=workers, retries=retries)
