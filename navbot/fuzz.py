"""Property-based fuzz of NavBrain's public calls and of its save files (hypothesis).

Two fuzzers, each counting what it saw in a ``FuzzCounts``:

- ``fuzz_calls``: random sequences of ``act``/``reward``/``act_batch``/``reward_batch``/
  ``explain``/``stats`` calls with hostile arguments (NaN/inf, huge ints, bools,
  strings, complex and object arrays, wrong shapes, unknown agents, overflowing rewards)
  on brains of every learner, with discrete and box actions. Invariant per call: it
  returns, or raises ``ValueError`` and the brain's whole state (every saved array) is
  unchanged; it finishes within ``timeout`` seconds.
- ``fuzz_files``: mutated save files (byte flips, truncation, header fields set to
  hostile JSON, arrays replaced or retyped or dropped, rng states naming other
  functions, lying zip sizes, pickles). Invariant: ``NavBrain.load`` raises ValueError or
  returns a brain that then ticks, saves and reloads; nothing is executed (a pickled
  object's ``__reduce__`` would set a flag; numpy's global generator must not move).

A hang is a call that exceeds ``timeout`` (SIGALRM; main thread, Unix only). Requires
hypothesis (the ``test`` extra).
"""

from __future__ import annotations

import io
import json
import os
import pickle
import signal
import struct
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import seed as hseed
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from navbot.brain import NavBrain
from navbot.persistence import brain_arrays

__all__ = ["FuzzCounts", "fuzz_calls", "fuzz_files", "make_brains"]

OBS = {"low": [-1.2, -0.07], "high": [0.5, 0.07]}
LO, HI = np.array(OBS["low"]), np.array(OBS["high"])
_SMALL = {  # small configs keep each brain cheap to snapshot
    "tabular": {"bins": 8},
    "case-based": {},
    "hedger": {"k": 6, "min_points": 3},
    "sarsa-lambda": {},
    "tile-coding": {},
}


@dataclass
class FuzzCounts:
    """What a fuzz run saw; ``failures`` holds a description of each broken invariant."""

    inputs: int = 0
    ok: int = 0
    value_errors: int = 0
    hangs: int = 0
    escapes: int = 0
    changed: int = 0
    executed: int = 0
    failures: list = field(default_factory=list)

    @property
    def bad(self) -> int:
        return self.hangs + self.escapes + self.changed + self.executed

    def line(self, what: str) -> str:
        return (
            f"{what}: {self.inputs} inputs, {self.ok} accepted, {self.value_errors} "
            f"ValueError; {self.hangs} hangs, {self.escapes} non-ValueError escapes, "
            f"{self.changed} state changes after an error, {self.executed} code executions"
        )

    def fail(self, kind: str, what: str) -> None:
        setattr(self, kind, getattr(self, kind) + 1)
        if len(self.failures) < 50:
            self.failures.append(f"{kind}: {what}")


class _Timeout(BaseException):
    """Raised by SIGALRM inside a call that overran (BaseException: no except catches it)."""


def _alarm(_signum, _frame):
    raise _Timeout


class _Deadline:
    def __init__(self, seconds: float):
        self.seconds = seconds

    def __enter__(self):
        self.old = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, self.seconds)

    def __exit__(self, *exc):
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, self.old)
        return False


def _describe(exc: BaseException) -> str:
    import traceback

    where = traceback.extract_tb(exc.__traceback__)[-1]
    return f"{type(exc).__name__}: {exc} (at {Path(where.filename).name}:{where.lineno})"


def _same(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if x.dtype != y.dtype or x.shape != y.shape:
            return False
        if not np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"):
            return False
    return True


def make_brains(seed: int = 0) -> list[NavBrain]:
    """One brain per learner and action space kind, warmed up with a few valid ticks."""
    from navbot.learners import LEARNERS

    brains = []
    rng = np.random.default_rng(seed)
    for name in sorted(LEARNERS):
        for act in ({"n": 3, "values": [-1.0, 0.0, 1.0]}, {"low": [-1.0], "high": [1.0]}):
            cfg = {"learner": name, "learner_config": dict(_SMALL.get(name, {}))}
            b = NavBrain(OBS, act, cfg, seed=seed)
            for t in range(30):
                b.act(rng.uniform(LO, HI), agent_id=t % 3)
                b.reward(-1.0, agent_id=t % 3, terminal=t % 11 == 10)
            b.act_batch(rng.uniform(LO, HI, (3, 2)), agent_ids=[0, "a", 2])
            brains.append(b)
    return brains


# -- hostile values -------------------------------------------------------------------
_huge_ints = st.sampled_from([10**400, -(10**400), 2**63, 2**64, -(2**63) - 1])
_floats = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [1e308, -1e308, 1e100, 9.9e99, -9.9e99, 5e-324, -0.0]
)
_scalars = st.one_of(
    _floats,
    st.integers(-(2**70), 2**70),
    _huge_ints,
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.binary(max_size=4),
    st.complex_numbers(max_magnitude=10),
    st.just(np.bool_(True)),
    st.just(np.float32("nan")),
    st.just(np.int64(2)),
)
_dtypes = st.sampled_from(["<f8", "<f4", "<i8", "|i1", "|u1", "|b1", "<c16", "<U3", ">f8"])
_arrays = hnp.arrays(_dtypes, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4))
_obj_arrays = st.lists(_scalars, max_size=3).map(lambda v: np.array(v + [None], dtype=object))
_anything = st.one_of(
    _scalars,
    _arrays,
    _obj_arrays,
    st.lists(_scalars, max_size=4),
    st.dictionaries(st.text(max_size=2), _scalars, max_size=2),
)
_in_box = st.tuples(
    st.floats(float(LO[0]), float(HI[0])), st.floats(float(LO[1]), float(HI[1]))
).map(list)
_obs = st.one_of(
    _in_box,
    _in_box.map(np.array),
    st.tuples(st.floats(-2, 2), st.floats(-0.2, 0.2)).map(list),
    st.lists(_scalars, min_size=2, max_size=2),
    st.lists(st.floats(-1, 1), max_size=4),
    st.lists(st.lists(st.floats(-1, 1), min_size=2, max_size=2), min_size=1, max_size=2),
    _anything,
)
_obs_batch = st.one_of(
    st.lists(_in_box, max_size=4),
    st.lists(_in_box, max_size=4).map(lambda v: np.array(v).reshape(len(v), 2)),
    st.lists(_obs, max_size=3),
    _anything,
)
_ids = st.one_of(st.integers(0, 3), st.sampled_from(["a", "b"]), _scalars)
_id_lists = st.one_of(
    st.none(),
    st.lists(st.integers(0, 3), max_size=4),
    st.lists(st.integers(0, 3), max_size=4, unique=True),
    st.lists(_ids, max_size=4),
    _anything,
)
_flags = st.one_of(st.booleans(), st.booleans(), _scalars, _arrays)
_rewards = st.one_of(st.floats(-5, 5), st.floats(-5, 5), _floats, _scalars, _arrays)
_reward_lists = st.one_of(
    st.lists(st.floats(-5, 5), max_size=4), st.lists(_scalars, max_size=4), _anything
)
_MISSING = object()


def _kw(**values) -> dict:
    return {k: v for k, v in values.items() if v is not _MISSING}


def _opt(strategy):
    return st.one_of(st.just(_MISSING), strategy)


_ops = st.one_of(
    st.tuples(st.just("act"), _obs, st.fixed_dictionaries({}, optional={
        "explore": _flags, "agent_id": _ids, "learn": _flags})),
    st.tuples(st.just("reward"), _rewards, st.fixed_dictionaries({}, optional={
        "terminal": _flags, "truncated": _flags, "agent_id": _ids, "final_obs": _obs})),
    st.tuples(st.just("act_batch"), _obs_batch, st.fixed_dictionaries({}, optional={
        "agent_ids": _id_lists, "explore": _flags, "learn": _flags})),
    st.tuples(st.just("reward_batch"), _reward_lists, st.fixed_dictionaries({}, optional={
        "terminal": _flags, "truncated": _flags, "agent_ids": _id_lists,
        "final_obs": _obs_batch})),
    st.tuples(st.just("explain"), _obs, st.just({})),
    st.tuples(st.just("stats"), st.none(), st.just({})),
)  # fmt: skip


def _call(brain: NavBrain, op: tuple, counts: FuzzCounts, timeout: float) -> None:
    name, arg, kwargs = op
    before = brain_arrays(brain)
    counts.inputs += 1
    what = f"{brain.learner.name} {name}({arg!r:.80}, {kwargs!r:.120})"
    try:
        with _Deadline(timeout):
            if name == "stats":
                brain.stats()
            else:
                getattr(brain, name)(arg, **kwargs)
    except ValueError:
        counts.value_errors += 1
        if not _same(before, brain_arrays(brain)):
            counts.fail("changed", what)
    except _Timeout:
        counts.fail("hangs", what)
    except Exception as exc:  # the invariant under test: nothing but ValueError escapes
        counts.fail("escapes", f"{what} -> {_describe(exc)}"[:400])
    else:
        counts.ok += 1


def _settings(examples: int, seed: int):
    def wrap(f):
        f = settings(
            max_examples=examples,
            deadline=None,
            database=None,
            suppress_health_check=list(HealthCheck),
            derandomize=False,
        )(f)
        return hseed(seed)(f)

    return wrap


def fuzz_calls(
    examples: int = 200, seed: int = 0, timeout: float = 10.0, brains=None
) -> FuzzCounts:
    """Run ``examples`` hypothesis examples of 1-6 calls each; returns the counts."""
    counts = FuzzCounts()
    brains = make_brains(seed) if brains is None else brains

    @_settings(examples, seed)
    @given(st.integers(0, len(brains) - 1), st.lists(_ops, min_size=1, max_size=6))
    def run(i, ops):
        for op in ops:
            _call(brains[i], op, counts, timeout)

    run()
    return counts


# -- save files -----------------------------------------------------------------------
class _Boom:
    """A pickle whose loading would run code: it sets ``_Boom.ran``."""

    ran = False

    def __reduce__(self):
        return (_Boom._explode, ())

    @staticmethod
    def _explode():
        _Boom.ran = True
        return "exploded"


def _npz_bytes(arrays: dict, compress: bool) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    return buf.getvalue()


_json_values = st.recursive(
    st.one_of(
        st.none(), st.booleans(), st.integers(-(2**70), 2**70), _huge_ints,
        st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=6),
        st.sampled_from(["seed", "__import__", "PCG64", "MT19937", "case-based", "box"]),
    ),
    lambda inner: st.lists(inner, max_size=3)
    | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)  # fmt: skip


def _paths(obj, prefix=()):
    """Every (path, value) in a JSON object, for picking a field to mutate."""
    yield prefix, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, prefix + (i,))


def _set(obj, path, value):
    if not path:
        return value
    cur = obj
    for p in path[:-1]:
        cur = cur[p]
    cur[path[-1]] = value
    return obj


def _mutate_json(data, blob: bytes) -> bytes:
    """A JSON document (the header or an rng state) with one field replaced or removed."""
    try:
        doc = json.loads(blob.decode())
    except (UnicodeDecodeError, ValueError):  # not JSON: flip a byte instead
        raw = bytearray(blob or b"\0")
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= 0x5A
        return bytes(raw)
    paths = list(_paths(doc))
    path, _ = paths[data.draw(st.integers(0, len(paths) - 1))]
    kind = data.draw(st.integers(0, 3))
    if kind == 0 or not path:
        doc = _set(doc, path, data.draw(_json_values))
    elif kind == 1:
        parent = doc
        for p in path[:-1]:
            parent = parent[p]
        del parent[path[-1]]
    elif kind == 2:
        text = json.dumps(doc)
        token = data.draw(st.sampled_from(["NaN", "Infinity", "-Infinity", "1e400", "[" * 3000]))
        return text.replace(json.dumps(doc_value(doc, path)), token, 1).encode()
    else:
        doc = _set(doc, path, data.draw(_huge_ints | st.just([[[[]]]]) | st.just(-1)))
    return json.dumps(doc).encode()


def doc_value(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def _flip_bytes(data, base: bytes) -> bytes:
    raw = bytearray(base)
    for _ in range(data.draw(st.integers(1, 8))):
        raw[data.draw(st.integers(0, len(raw) - 1))] ^= data.draw(st.integers(1, 255))
    return bytes(raw)


def _truncate(data, base: bytes) -> bytes:
    return base[: data.draw(st.integers(0, len(base) - 1))]


def _pickles(data, base: bytes) -> bytes:
    obj = data.draw(st.sampled_from(["pickle", "npy", "member"]))
    if obj == "pickle":
        return pickle.dumps(_Boom())
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.array([_Boom()], dtype=object), allow_pickle=True)
    if obj == "npy":
        return buf.getvalue()
    zbuf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(base)) as src, zipfile.ZipFile(zbuf, "w") as dst:
        victim = data.draw(st.sampled_from(src.namelist()))
        for n in src.namelist():
            dst.writestr(n, buf.getvalue() if n == victim else src.read(n))
    return zbuf.getvalue()


def _lying_sizes(data, base: bytes) -> bytes:
    """Lying sizes in the central directory."""
    raw = bytearray(base)
    at = raw.rfind(b"PK\x01\x02")
    offsets = [at + 20, at + 24]  # compressed, uncompressed size
    off = data.draw(st.sampled_from(offsets))
    size = data.draw(st.sampled_from([0, 1, 2**31, 2**32 - 1, 7]))
    raw[off : off + 4] = struct.pack("<I", size)
    return bytes(raw)


def _mutate_header(data, arrays: dict, keys: list, key: str) -> None:
    arrays["header"] = np.frombuffer(_mutate_json(data, bytes(arrays["header"])), np.uint8)


def _mutate_rng(data, arrays: dict, keys: list, key: str) -> None:
    """An rng state, if any (else the header)."""
    rngs = [k for k in keys if k.endswith("rng")] or ["header"]
    k = data.draw(st.sampled_from(rngs))
    arrays[k] = np.frombuffer(_mutate_json(data, bytes(arrays[k])), np.uint8)


def _replace_array(data, arrays: dict, keys: list, key: str) -> None:
    arrays[key] = data.draw(_arrays)


def _retype_or_reshape(data, arrays: dict, keys: list, key: str) -> None:
    a = arrays[key]
    if data.draw(st.booleans()):
        arrays[key] = a.astype(data.draw(_dtypes.filter(lambda d: d != "<U3")))
    else:
        arrays[key] = a.reshape(-1) if a.ndim != 1 else a.reshape(1, -1)


def _drop_or_add(data, arrays: dict, keys: list, key: str) -> None:
    if data.draw(st.booleans()):
        del arrays[key]
    else:
        arrays[data.draw(st.sampled_from(["extra", "learner.extra", "pending_x"]))] = np.zeros(3)


def _bad_values(data, arrays: dict, keys: list, key: str) -> None:
    """NaN/inf/huge into a float array, or out of range ints."""
    a = arrays[key].copy()
    if a.size and a.dtype.kind in "fiu":
        flat = a.reshape(-1)
        i = data.draw(st.integers(0, flat.size - 1))
        if a.dtype.kind == "f":
            pool = [np.nan, np.inf, -1e308, 1e300]
        else:
            info = np.iinfo(a.dtype)
            pool = [info.min, info.max, min(info.max, 10**9)]
        flat[i] = data.draw(st.sampled_from(pool))
        arrays[key] = a


#: mutations 0-3 of the whole file, 4-9 of one of its arrays (the draw order is the fuzz's seed)
_FILE_MUTATIONS = (_flip_bytes, _truncate, _pickles, _lying_sizes)
_ARRAY_MUTATIONS = (
    _mutate_header,
    _mutate_rng,
    _replace_array,
    _retype_or_reshape,
    _drop_or_add,
    _bad_values,
)


def _mutate(data, base: bytes) -> bytes:
    """One mutated file from the valid save ``base``."""
    kind = data.draw(st.integers(0, 9), label="mutation")
    if kind < len(_FILE_MUTATIONS):
        return _FILE_MUTATIONS[kind](data, base)
    with zipfile.ZipFile(io.BytesIO(base)) as zf:
        arrays = {n[:-4]: np.lib.format.read_array(io.BytesIO(zf.read(n))) for n in zf.namelist()}
    keys = sorted(arrays)
    key = data.draw(st.sampled_from(keys))
    _ARRAY_MUTATIONS[kind - len(_FILE_MUTATIONS)](data, arrays, keys, key)
    return _npz_bytes(arrays, data.draw(st.booleans()))


def fuzz_files(
    examples: int = 100, seed: int = 0, timeout: float = 10.0, brains=None, tmpdir=None
) -> FuzzCounts:
    """Run ``examples`` mutated save files through ``NavBrain.load``; returns the counts."""
    counts = FuzzCounts()
    brains = make_brains(seed) if brains is None else brains
    owned = tmpdir is None
    tmp = Path(tempfile.mkdtemp(prefix="navbot-fuzz-") if owned else tmpdir)
    bases = []
    for b in brains:
        p = tmp / "base.npz"
        b.save(p)
        bases.append(p.read_bytes())
    path = tmp / "mutated.npz"

    @_settings(examples, seed)
    @given(st.integers(0, len(bases) - 1), st.data())
    def run(i, data):
        blob = _mutate(data, bases[i])
        path.write_bytes(blob)
        rng_state = np.random.get_state()  # hypothesis seeds it per example
        counts.inputs += 1
        what = f"mutated save of brain {i} ({len(blob)} bytes)"
        try:
            with _Deadline(timeout):
                loaded = NavBrain.load(path)
        except ValueError:
            counts.value_errors += 1
        except _Timeout:
            counts.fail("hangs", what)
        except Exception as exc:
            counts.fail("escapes", f"{what}: load -> {_describe(exc)}"[:400])
        else:
            _smoke(loaded, counts, what, tmp, timeout)
        if _Boom.ran or not np.array_equal(np.random.get_state()[1], rng_state[1]):
            counts.fail("executed", what)
            _Boom.ran = False
            np.random.set_state(rng_state)

    try:
        run()
    finally:
        if owned:
            for f in tmp.iterdir():
                f.unlink()
            os.rmdir(tmp)
    return counts


def _smoke(brain: NavBrain, counts: FuzzCounts, what: str, tmp: Path, timeout: float) -> None:
    """A loaded brain must tick, save and reload."""
    try:
        with _Deadline(timeout):
            for agent in [*brain.pending_agents()[:2], "fresh"]:
                brain.act([0.0, 0.0], agent_id=agent)
                brain.reward(-1.0, agent_id=agent)
            brain.act_batch(np.zeros((2, 2)), explore=False)
            brain.save(tmp / "resaved.npz")
            try:
                NavBrain.load(tmp / "resaved.npz")
            except ValueError as exc:  # a counter loaded at the 2**62 limit, then counted on
                if "beyond 2**62" not in str(exc):
                    raise
    except _Timeout:
        counts.fail("hangs", f"{what}: loaded, then a tick hung")
    except Exception as exc:
        counts.fail("escapes", f"{what}: loaded, then {_describe(exc)}"[:400])
    else:
        counts.ok += 1
