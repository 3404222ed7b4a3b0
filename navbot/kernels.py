"""The learners' numba kernels: cache location, plain-Python twins, once-per-process warm-up.

The machinery behind ``navbot.warmup`` (read its docstring for what warm-up does). The
brain class to drive is passed in, so that ``navbot.brain`` can start a warm-up without
importing ``navbot.warmup``, which imports it back.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
import types
from pathlib import Path

__all__ = [
    "warmup",
    "warmup_done",
    "wait_warmup",
    "status",
    "configure_cache",
    "kernel_cache_dir",
    "python_kernels",
    "twins_supported",
]

_lock = threading.RLock()  # re-entered: warm-up itself builds brains
_FRESH = {"done": False, "thread": None, "seconds": None, "compiled": None, "error": None}
_state: dict = dict(_FRESH)
_saved: list = []  # (class, attribute, original function) while switches are in place


def _restore() -> None:
    while _saved:
        owner_cls, name, v = _saved.pop()
        setattr(owner_cls, name, v)


def _after_fork() -> None:
    # a forked child has no warm-up thread: back to the compiled kernels, warm-up undone
    _restore()
    _state.clear()
    _state.update(_FRESH)


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork)


def _package_dir() -> Path:
    return Path(__file__).resolve().parent


def configure_cache() -> None:
    """Point numba's cache at a writable folder when navbot's own folder is read-only.

    Must run before numba is imported (navbot/learners imports it through this module).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    if not os.access(_package_dir() / "learners", os.W_OK):
        root = Path(os.environ.get("NAVBOT_CACHE", Path.home() / ".cache" / "navbot"))
        os.environ["NUMBA_CACHE_DIR"] = str(root / "numba")


def kernel_cache_dir() -> str:
    """Where the compiled kernels are (or will be) cached."""
    return os.environ.get("NUMBA_CACHE_DIR") or str(_package_dir() / "learners" / "__pycache__")


# -- plain-Python twins of the kernels, used while the warm-up thread compiles -------------
def _dispatchers(modules) -> dict[int, object]:
    from numba.core.registry import CPUDispatcher

    found = {}
    for m in modules:
        for v in list(vars(m).values()):
            if isinstance(v, CPUDispatcher):
                found[id(v)] = v
    return found


def _kernel_modules() -> list[types.ModuleType]:
    import navbot.learners  # noqa: F401  (imports every learner and its kernels)

    mods = [m for n, m in list(sys.modules.items()) if n.startswith("navbot.") and m]
    return [m for m in mods if _dispatchers([m])]


def _twins_supported(modules) -> bool:
    """Plain-Python twins need their arguments readable from Python: a numba struct
    (structref) passed to a kernel must carry its fields as Python attributes too
    (``make_bundle`` in the learners does). Checked on the structs' classes by a flag."""
    try:
        from numba.experimental.structref import StructRefProxy
    except ImportError:
        return True
    for m in modules:
        for v in vars(m).values():
            if isinstance(v, type) and issubclass(v, StructRefProxy):
                if not getattr(m, "make_bundle", None):
                    return False
    return True


def _python_twins(modules) -> dict[int, types.FunctionType]:
    """For every numba dispatcher: its Python function, calling the other twins."""
    disp = _dispatchers(modules)
    twins: dict[int, types.FunctionType] = {}
    env: dict[int, dict] = {}  # one globals copy per module
    for key, d in disp.items():
        f = d.py_func
        g = env.setdefault(id(f.__globals__), dict(f.__globals__))
        twins[key] = types.FunctionType(f.__code__, g, f.__name__, f.__defaults__, f.__closure__)
    for g in env.values():
        for name, v in list(g.items()):
            if id(v) in twins:
                g[name] = twins[id(v)]
    return twins


class _Switch:
    """A module global that calls the compiled kernel in the warm-up thread (and once
    warm-up is done) and the plain-Python twin in every other thread meanwhile."""

    def __init__(self, compiled, twin, owner: int | None):
        self.compiled, self.twin, self.owner = compiled, twin, owner

    def __call__(self, *args):
        if self.owner is None:  # python_kernels(): always the twin
            pass
        elif _state["done"] or threading.get_ident() == self.owner:
            return self.compiled(*args)
        import numpy as np

        with np.errstate(all="ignore"):  # the compiled kernels wrap int64 silently too
            return self.twin(*args)


def _rebind(f, g: dict, switched: dict, names: set):
    """``f`` with ``switched`` as its globals, if it is a function of ``g`` calling a kernel."""
    if not isinstance(f, types.FunctionType) or f.__globals__ is not g:
        return None
    if not names & set(f.__code__.co_names):
        return None
    return types.FunctionType(f.__code__, switched, f.__name__, f.__defaults__, f.__closure__)


def _patch(owner: int | None) -> list[tuple[object, str, object]]:
    """Rebind the Python code that calls kernels so that it calls them through switches.

    Numba resolves a kernel's callees in the real module globals, so those stay as they
    are; the functions and methods calling kernels get a copy of their module's globals
    in which every kernel (or a wrapper holding one in ``.dispatcher``) is a switch.
    """
    modules = _kernel_modules()
    twins = _python_twins(modules)
    saved = []
    for m in modules:
        g = vars(m)
        switched = dict(g)
        names = set()
        for name, v in g.items():
            target = v if isinstance(v, type) else getattr(v, "dispatcher", v)
            if id(target) in twins:
                switched[name] = _Switch(v, twins[id(target)], owner)
                names.add(name)

        for v in list(g.values()):
            if isinstance(v, type) and v.__module__ == m.__name__:
                for attr, f in list(vars(v).items()):
                    new = _rebind(f, g, switched, names)
                    if new is not None:
                        saved.append((v, attr, f))
                        setattr(v, attr, new)
    return saved


# -- driving every learner kind -------------------------------------------------------------
def _brain_configs() -> list[dict]:
    """A brain config per learner kind and, for a learner with presets, per preset: a
    preset can switch kernels (model-free ticks use others than planning ones)."""
    from navbot.learners import LEARNERS

    out = []
    for name, (_, cfg_cls) in LEARNERS.items():
        out.append({"learner": name})
        out += [{"learner": name, "preset": p} for p in getattr(cfg_cls, "PRESETS", {})]
    return out


def _drive_all(brain_cls: type) -> None:
    """A few ticks of a tiny brain per learner kind, preset and action kind, plus save/load."""
    import tempfile

    import numpy as np

    obs_space = {"low": [-1.0, -1.0], "high": [1.0, 1.0]}
    rng = np.random.default_rng(0)
    states = rng.uniform(-1.0, 1.0, (40, 2))
    # a background warm-up can still be saving when the interpreter exits and the
    # directory's finalizer runs: a failed cleanup there is harmless, not a traceback
    with tempfile.TemporaryDirectory(prefix="navbot-warmup-", ignore_cleanup_errors=True) as tmp:
        for config in _brain_configs():
            for act_space in ({"n": 3}, {"low": [-1.0], "high": [1.0]}):
                try:
                    brain = brain_cls(obs_space, act_space, config, seed=0)
                except ValueError:  # a learner that does not take this action kind
                    continue
                _drive(brain, states)
                path = Path(tmp) / "brain.npz"
                brain.save(path)
                brain_cls.load(path).act(states[1])


def _drive(brain, states) -> None:
    """The calls a game makes: act and reward (terminal and truncated), greedy act, batches
    of agents, explain."""
    import numpy as np

    for t, s in enumerate(states[:20]):
        brain.act(s)
        trunc = t == 14
        final = s if trunc else None
        brain.reward(-1.0, terminal=t == 9, truncated=trunc, final_obs=final)
    brain.act(states[0], explore=False)
    ids = list(range(4))
    brain.act_batch(states[20:24], agent_ids=ids)
    brain.reward_batch(np.full(4, -1.0), agent_ids=ids)
    brain.act_batch(states[24:], explore=False)
    brain.explain(states[0])


def _compile_in_child() -> bool:
    """Fill the on-disk cache from a child process at a lower priority; True if it ran."""
    import subprocess

    env = dict(os.environ)
    root = str(_package_dir().parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    code = "import navbot.warmup as w; w.warmup()"
    nice = (lambda: os.nice(5)) if hasattr(os, "nice") else None
    try:
        subprocess.run(
            [sys.executable, "-c", code],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=nice,
            timeout=600,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return False  # then the thread compiles in-process
    return True


def _cache_misses() -> int | None:
    """How many kernel versions this process compiled instead of loading (None: unknown)."""
    try:
        disp = _dispatchers(_kernel_modules()).values()
        return sum(sum(d.stats.cache_misses.values()) for d in disp)
    except Exception:  # numba internals
        return None


def _any_cached() -> bool | None:
    """Whether some kernel has a cache index on disk: an earlier warm-up ran (None: cannot
    tell). Not every kernel has one: a kernel no warm-up call reaches is never compiled."""
    try:
        disp = _dispatchers(_kernel_modules()).values()
        return any(os.path.exists(d._cache._cache_file._index_path) for d in disp)
    except Exception:  # numba internals
        return None


def _announce_if_compiling(stream) -> threading.Event:
    """Say so, once, as soon as the warm-up compiles a kernel (a cache load stays quiet).
    Set the returned event to stop watching."""
    stop = threading.Event()

    def watch() -> None:
        while not stop.wait(0.5) and not _state["done"]:
            if (_cache_misses() or 0) > 0:
                print(
                    "compiling kernels (once; later runs load them from the cache) ...",
                    file=stream,
                    flush=True,
                )
                return

    threading.Thread(target=watch, name="navbot-warmup-watch", daemon=True).start()
    return stop


def _run(brain_cls: type, verbose: bool, stream) -> None:
    t0 = time.perf_counter()
    try:
        _drive_all(brain_cls)
    except Exception as exc:  # warm-up is an optimisation: never break the caller
        _state["error"] = f"{type(exc).__name__}: {exc}"
    _state["seconds"] = time.perf_counter() - t0
    _state["compiled"] = _cache_misses()
    _state["done"] = True
    if _state["error"] and verbose:
        print(f"kernel warm-up failed: {_state['error']}", file=stream, flush=True)
    elif verbose:
        fresh = _state["compiled"] or _state.get("child")
        how = "compiled and cached" if fresh else "loaded from the cache"
        print(
            f"kernels {how} in {_state['seconds']:.1f} s ({kernel_cache_dir()})",
            file=stream,
            flush=True,
        )


def warmup(brain_cls: type, background: bool = False, verbose: bool = False, stream=None) -> dict:
    """Compile or load every numba kernel navbot's learners use, driving ``brain_cls``
    (``NavBrain``); once per process.

    ``background=True`` returns at once; the kernels are compiled in a child process
    (fills the disk cache) and then loaded by a daemon thread. Meanwhile kernel calls from
    any other thread run as plain Python (same results, slower). ``verbose`` prints
    ``compiling kernels (once) ...`` first when the cache is empty, and one line with the
    duration at the end, to ``stream`` (default stderr). Returns ``status()``.
    """
    stream = stream or sys.stderr
    with _lock:
        if _state["done"] or _state["thread"] is not None:
            if verbose and _state["done"]:
                print("kernels ready (warmed up earlier in this process)", file=stream)
            return status()
        if not background:
            _state["thread"] = threading.current_thread()
            watching = _announce_if_compiling(stream) if verbose else None
            try:
                _run(brain_cls, verbose, stream)
            finally:
                if watching is not None:
                    watching.set()
            return status()
        ready = threading.Event()

        def body() -> None:
            twins = False
            try:
                twins = _twins_supported(_kernel_modules())
                if twins:
                    _saved.extend(_patch(threading.get_ident()))
            finally:
                ready.set()
            try:
                if twins and not _any_cached():
                    _state["child"] = _compile_in_child()  # no GIL shared with the game
                _run(brain_cls, verbose, stream)  # now a cache load
            finally:
                _restore()

        t = threading.Thread(target=body, name="navbot-warmup", daemon=True)
        _state["thread"] = t
        t.start()
        ready.wait()
    return status()


def twins_supported() -> bool:
    """Whether the kernels can run as plain Python while a background warm-up compiles."""
    return _twins_supported(_kernel_modules())


@contextlib.contextmanager
def python_kernels():
    """Within this block every kernel runs as plain Python (for tests; not thread-safe)."""
    if not twins_supported():
        raise RuntimeError("these kernels take numba structs: they cannot run as plain Python")
    saved = _patch(None)
    try:
        yield
    finally:
        for owner_cls, name, v in reversed(saved):
            setattr(owner_cls, name, v)


def warmup_done() -> bool:
    return bool(_state["done"])


def wait_warmup(timeout: float | None = None) -> bool:
    """Block until a background warm-up finished; True if it did."""
    t = _state["thread"]
    if isinstance(t, threading.Thread) and t is not threading.current_thread():
        t.join(timeout)
    return warmup_done()


def status() -> dict:
    return {k: _state[k] for k in ("done", "seconds", "compiled", "error")}
