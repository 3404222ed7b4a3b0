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
import zipfile
from pathlib import Path

import numpy as np

from navbot.io import atomic_write_npz, load_npz
from navbot.spaces import space_from_dict

__all__ = ["FORMAT", "VERSION", "load_brain", "save_brain"]

FORMAT = "navbot-brain"
VERSION = 1


def save_brain(brain, path: str | os.PathLike) -> None:
    """Write the whole brain to ``path`` (.npz, no pickle), atomically."""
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
        "header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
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
    atomic_write_npz(path, **arrays)


def load_brain(path: str | os.PathLike, cls=None):
    """Read a brain written by ``save_brain``; a corrupt or foreign file raises ValueError.

    ``cls`` is the NavBrain class to build (a subclass, say). A missing file raises the
    usual OSError. Nothing in the file is executed.
    """
    if cls is None:
        from navbot.brain import NavBrain as cls
    path = Path(path)
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic != b"PK\x03\x04":
        raise ValueError(f"{path}: not a navbot brain file (not an .npz archive)")
    try:
        arrays = load_npz(path)
    except (zipfile.BadZipFile, NotImplementedError, RuntimeError) as exc:
        raise ValueError(f"{path}: not a readable navbot brain file ({exc})") from exc
    try:
        header = json.loads(bytes(np.asarray(arrays["header"], dtype=np.uint8)).decode())
    except (KeyError, TypeError, ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a navbot brain file (no readable header)") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path}: not a navbot brain file (format is not {FORMAT!r})")
    if header.get("version") != VERSION:
        raise ValueError(
            f"{path}: navbot brain format version {header.get('version')!r} is not "
            f"supported (this navbot reads version {VERSION})"
        )
    try:
        return _from_saved(cls, header, arrays)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        raise ValueError(f"{path}: corrupt navbot brain file: {exc}") from exc


def _from_saved(cls, header: dict, arrays: dict):
    from navbot.brain import _check_agent_id

    brain = cls(
        space_from_dict(header["observation_space"]),
        space_from_dict(header["action_space"]),
        config=header["config"],
        seed=header["seed"],
    )
    prefix = "learner."
    learner_state = {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
    brain.learner.set_state(learner_state)
    counts = header["counts"]
    if set(counts) != set(brain._counts):
        raise ValueError(f"counters {sorted(counts)} do not match {sorted(brain._counts)}")
    brain._counts = {k: int(v) for k, v in counts.items()}
    ids = [_check_agent_id(a) for a in header["agents"]]
    rewarded = [bool(x) for x in header["rewarded"]]
    S = np.asarray(arrays["pending_states"], dtype=np.float64)
    A = arrays["pending_actions"]
    R = np.asarray(arrays["pending_rewards"], dtype=np.float64)
    m = len(ids)
    if len(set(ids)) != m or len(rewarded) != m or len(S) != m or len(A) != m or len(R) != m:
        raise ValueError(f"pending transitions disagree in length ({m} agents)")
    for i, agent_id in enumerate(ids):
        s, _ = brain._check_obs(S[i], "saved pending state")
        if brain._discrete:
            a = brain.action_space.check("saved pending action", A[i])
        else:
            a = np.asarray(A[i], dtype=np.float64).copy()
        brain._pending[agent_id] = [s, a, float(R[i]), rewarded[i]]
    return brain
