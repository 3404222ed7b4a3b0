"""NavBrain's save file: one ``.npz`` (no pickle) with a JSON header, written atomically.

The file holds:

- ``header``: a uint8 array of JSON with the format name and version, both spaces, the
  resolved learner config, the seed, the counters, the agent ids and their rewarded flags;
- ``pending_states``, ``pending_actions``, ``pending_rewards``: the pending transitions;
- ``learner.*``: the learner's ``get_state()`` arrays, rng included.

``load_brain`` checks the zip magic number, reads with ``allow_pickle=False``, then the
format and the version; any error while rebuilding becomes a ``ValueError`` naming the file.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from navbot.io import MAX_BYTES, atomic_write_npz, load_npz
from navbot.spaces import space_from_dict

__all__ = ["FORMAT", "VERSION", "brain_arrays", "load_brain", "save_brain"]

FORMAT = "navbot-brain"
VERSION = 2
#: versions load_brain reads (1 lacks the header's array list)
READS = (1, 2)
HEADER_KEYS = (
    "format", "version", "observation_space", "action_space", "config", "seed", "counts",
    "agents", "rewarded",
)  # fmt: skip
MAX_HEADER = 1 << 20
#: the largest magnitude a learner's float array may hold in a file (the largest value a
#: learner reaches is about REWARD_LIMIT / (1 - gamma), far below)
VALUE_LIMIT = 1e150


def save_brain(brain, path: str | os.PathLike) -> None:
    """Write the whole brain to ``path`` (.npz, no pickle), atomically."""
    atomic_write_npz(path, **brain_arrays(brain))


def brain_arrays(brain) -> dict[str, np.ndarray]:
    """The arrays ``save_brain`` writes, header included (the brain's whole state)."""
    pending = brain._pending
    ids = list(pending)
    header = {
        "format": FORMAT,
        "version": VERSION,
        "observation_space": brain.observation_space.to_dict(),
        "action_space": brain.action_space.to_dict(),
        "config": {
            "learner": brain.config.learner,
            "learner_config": dataclasses.asdict(brain.learner.config),
            "out_of_box": brain.config.out_of_box,
        },
        "seed": brain.seed,
        "counts": dict(brain._counts),
        "agents": ids,
        "rewarded": [bool(pending[a][3]) for a in ids],
    }
    d = brain.observation_space.dim
    arrays = {
        "pending_states": np.array([pending[a][0] for a in ids]).reshape(len(ids), d),
        "pending_rewards": np.array([pending[a][2] for a in ids], dtype=np.float64),
    }
    if brain._discrete:
        arrays["pending_actions"] = np.array([pending[a][1] for a in ids], np.int64)
    else:
        k = brain.action_space.dim
        acts = [np.asarray(pending[a][1], np.float64) for a in ids]
        arrays["pending_actions"] = np.array(acts).reshape(len(ids), k)
    for key, value in brain.learner.get_state().items():
        arrays[f"learner.{key}"] = np.asarray(value)
    header["arrays"] = {k: [v.dtype.str, list(v.shape)] for k, v in arrays.items()}
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return arrays


def load_brain(cls, path: str | os.PathLike, max_bytes: int = MAX_BYTES):
    """Read a brain written by ``save_brain``; a corrupt or foreign file raises ValueError.

    ``cls`` is the NavBrain class to build (or a subclass); ``max_bytes`` bounds the file
    on disk and decompressed. A missing file raises the usual OSError. Nothing in the file
    is executed, and nothing is built before the header and every array's dtype and shape
    have been checked.
    """
    path = Path(path)
    with open(path, "rb", opener=_nonblocking) as f:
        magic = f.read(4)
    if magic != b"PK\x03\x04":
        raise ValueError(f"{path}: not a navbot brain file (not an .npz archive)")
    arrays = load_npz(path, max_bytes=max_bytes)
    header = _read_header(path, arrays)
    try:
        return _from_saved(cls, header, arrays)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, ArithmeticError) as exc:
        raise ValueError(f"{path}: corrupt navbot brain file: {exc}") from exc
    except RecursionError as exc:
        raise ValueError(f"{path}: corrupt navbot brain file: nested too deeply") from exc


def _nonblocking(path, flags):
    return os.open(path, flags | getattr(os, "O_NONBLOCK", 0))


def _no_constant(name: str):
    raise ValueError(f"JSON constant {name} is not allowed")


def _read_header(path: Path, arrays: dict) -> dict:
    h = arrays.get("header")
    if h is None or h.dtype != np.uint8 or h.ndim != 1 or h.size > MAX_HEADER:
        raise ValueError(f"{path}: not a navbot brain file (no readable header)")
    try:
        header = json.loads(bytes(h).decode(), parse_constant=_no_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: not a navbot brain file (no readable header)") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path}: not a navbot brain file (format is not {FORMAT!r})")
    version = header.get("version")
    if isinstance(version, bool) or version not in READS:
        raise ValueError(
            f"{path}: navbot brain format version {version!r} is not supported (this "
            f"navbot reads versions {list(READS)})"
        )
    keys = set(HEADER_KEYS) | ({"arrays"} if version >= 2 else set())
    if set(header) != keys:
        raise ValueError(
            f"{path}: corrupt navbot brain file: header keys {sorted(header)}, expected "
            f"{sorted(keys)}"
        )
    return header


def _int(name: str, v, lo: int = 0, hi: int = 2**63 - 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {_short(v)}")
    return v


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 120 else text[:120] + "..."


def _check_arrays(brain, header: dict, arrays: dict) -> dict:
    """The learner's arrays, after checking every array's dtype and shape."""
    m = len(header["agents"])
    d = brain.observation_space.dim
    a_shape = (m,) if brain._discrete else (m, brain.action_space.dim)
    expected = {
        "pending_states": (np.dtype(np.float64), (m, d)),
        "pending_actions": (np.dtype(np.int64 if brain._discrete else np.float64), a_shape),
        "pending_rewards": (np.dtype(np.float64), (m,)),
    }
    fresh = {f"learner.{k}": np.asarray(v) for k, v in brain.learner.get_state().items()}
    names = set(arrays) - {"header"}
    if names != set(expected) | set(fresh):
        raise ValueError(
            f"arrays {sorted(names)} do not match the expected {sorted(set(expected) | set(fresh))}"
        )
    manifest = header.get("arrays")
    if manifest is not None:
        if not isinstance(manifest, dict) or set(manifest) != names:
            raise ValueError("the header's array list does not match the arrays in the file")
    for key in sorted(names):
        arr = arrays[key]
        if manifest is not None and manifest[key] != [arr.dtype.str, list(arr.shape)]:
            raise ValueError(
                f"array {key!r} is {arr.dtype.str} {list(arr.shape)}, the header says "
                f"{_short(manifest[key])}"
            )
        if key in expected:
            dtype, shape = expected[key]
            if arr.dtype != dtype or arr.shape != shape:
                raise ValueError(
                    f"array {key!r} must be {dtype} of shape {shape}, got {arr.dtype} {arr.shape}"
                )
        else:
            ref = fresh[key]
            # the leading dimension may grow (cases, points); dtype and the rest may not
            if arr.dtype != ref.dtype or arr.ndim != ref.ndim or arr.shape[1:] != ref.shape[1:]:
                raise ValueError(
                    f"array {key!r} must be {ref.dtype} of shape (*, {list(ref.shape[1:])}) "
                    f"as this learner saves it, got {arr.dtype} {arr.shape}"
                )
        if arr.dtype.kind == "f" and np.isnan(arr).any():
            raise ValueError(f"array {key!r} holds NaN")
        # values far below float64's end, so learning on from them cannot overflow
        if arr.dtype.kind == "f" and key.startswith("learner."):
            finite = np.abs(arr[np.isfinite(arr)])
            if finite.size and finite.max() > VALUE_LIMIT:
                raise ValueError(f"array {key!r} holds a value beyond {VALUE_LIMIT:g}")
        # signed counters and indices: far from int64's ends, so counting on cannot overflow
        if arr.dtype.kind == "i" and arr.size and np.abs(arr).max(initial=0) > 2**62:
            raise ValueError(f"array {key!r} holds an integer beyond 2**62")
    prefix = "learner."
    return {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}


def _from_saved(cls, header: dict, arrays: dict):
    from navbot.checks import REWARD_LIMIT, _check_agent_id

    config = header["config"]
    if not isinstance(config, dict):
        raise ValueError(f"config must be a dict, got {_short(config)}")
    brain = cls(
        space_from_dict(header["observation_space"]),
        space_from_dict(header["action_space"]),
        config=config,
        seed=_int("seed", header["seed"]),
    )
    agents, rewarded, counts = header["agents"], header["rewarded"], header["counts"]
    if not isinstance(agents, list) or not isinstance(rewarded, list):
        raise ValueError("agents and rewarded must be lists")
    if not isinstance(counts, dict) or set(counts) != set(brain._counts):
        raise ValueError(f"counters {_short(counts)} do not match {sorted(brain._counts)}")
    counts = {k: _int(f"counter {k!r}", v) for k, v in counts.items()}
    ids = [_check_agent_id(a) for a in agents]
    if not all(isinstance(x, bool) for x in rewarded):
        raise ValueError(f"rewarded flags must be booleans, got {_short(rewarded)}")
    m = len(ids)
    if len(set(ids)) != m or len(rewarded) != m:
        raise ValueError(f"pending transitions disagree in length ({m} agents)")
    learner_state = _check_arrays(brain, header, arrays)
    S, A, R = (arrays[k] for k in ("pending_states", "pending_actions", "pending_rewards"))
    if not np.all(np.abs(R) <= REWARD_LIMIT):
        raise ValueError(f"pending rewards must be finite and within {REWARD_LIMIT:g}")
    pending = {}
    for i, agent_id in enumerate(ids):
        s, _ = brain._check_obs(S[i], "saved pending state")
        if brain._discrete:
            a = brain.action_space.check("saved pending action", A[i])
        else:
            a = brain.action_space.check("saved pending action", A[i]).copy()
        pending[agent_id] = [s, a, float(R[i]), rewarded[i]]
    brain.learner.set_state(learner_state)
    brain._counts = counts
    brain._pending = pending
    return brain
