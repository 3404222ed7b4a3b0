"""Plain-format files: atomic writes, and a strict .npz reader for untrusted files.

Writes go to a temporary file in the target's directory, are fsynced, then renamed over
the target: a crash mid-save leaves the old file intact. The temporary name carries the
writer's pid (``.NAME.PID.XXXX.tmp``), so the next save to the same path can remove the
leftovers of writers that died (a kill during save) without touching a live writer's.

``load_npz`` never unpickles and reads only what it has checked: a regular file (a FIFO
or device would block or never end), at most ``max_bytes`` on disk and decompressed
(sizes are checked from the zip directory before anything is decompressed, and each
member is read with a bound, so a deflate bomb is refused without being inflated), at
most ``max_entries`` members, each a ``.npy`` of a plain numeric dtype whose byte count
matches its header's shape.
"""

from __future__ import annotations

import io
import json
import os
import re
import stat
import tempfile
import time
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = [
    "MAX_BYTES",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_npz",
    "load_npz",
    "read_regular_file",
]

#: default limit on a file read by load_npz: on disk, and all members decompressed
MAX_BYTES = 1 << 30
MAX_ENTRIES = 256
#: temporary files of a legacy name (no pid) are removed once this old, in seconds
STALE_AGE = 60.0
_DTYPE_KINDS = ("b", "i", "u", "f")


def _remove_stale_tmp(path: Path) -> int:
    """Remove ``.NAME.*.tmp`` leftovers of dead writers next to ``path``; returns the count."""
    prefix, removed = f".{path.name}.", 0
    pattern = re.compile(r"(\d+)\.[^.]+")
    try:
        names = os.listdir(path.parent)
    except OSError:
        return 0
    for name in names:
        if not (name.startswith(prefix) and name.endswith(".tmp")):
            continue
        tmp = path.parent / name
        m = pattern.fullmatch(name[len(prefix) : -len(".tmp")])
        try:
            if m is not None:
                pid = int(m.group(1))
                if pid == os.getpid() or _alive(pid):
                    continue  # a writer that may still be writing
            elif time.time() - tmp.lstat().st_mtime < STALE_AGE:
                continue
            if stat.S_ISREG(tmp.lstat().st_mode):
                tmp.unlink()
                removed += 1
        except OSError:
            pass  # another saver removed it first, or it is not ours to remove
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_tmp(path)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp"
    )
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; saved files follow the umask
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_json(path, obj) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def atomic_write_npz(path, **arrays) -> None:
    """Write arrays to ``path`` (.npz) atomically; object arrays are refused."""
    for k, v in arrays.items():
        if np.asarray(v).dtype == object:
            raise ValueError(f"array {k!r} has dtype object; only plain dtypes are saved")
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def read_regular_file(path: str | os.PathLike, max_bytes: int = MAX_BYTES) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``max_bytes``.

    Opened without blocking (a FIFO would otherwise wait for a writer) and checked with
    fstat on the open descriptor, so the file checked is the file read. A missing file
    raises the usual OSError; anything else that is wrong raises ValueError.
    """
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{path}: not a regular file")
        if st.st_size > max_bytes:
            raise ValueError(f"{path}: {st.st_size} bytes, over the {max_bytes}-byte limit")
        chunks, left = [], max_bytes + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise ValueError(f"{path}: grew beyond the {max_bytes}-byte limit while read")
    return data


def _read_npy(name: str, raw: bytes) -> np.ndarray:
    f = io.BytesIO(raw)
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
    elif version in ((2, 0), (3, 0)):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
    else:
        raise ValueError(f"member {name!r}: unsupported .npy version {version}")
    if dtype.hasobject or dtype.kind not in _DTYPE_KINDS or dtype.fields is not None:
        raise ValueError(f"member {name!r}: dtype {dtype} is not a plain numeric dtype")
    if any(n < 0 for n in shape):
        raise ValueError(f"member {name!r}: negative shape {shape}")
    count = 1
    for n in shape:
        count *= int(n)
    data = raw[f.tell() :]
    if count * dtype.itemsize != len(data):
        raise ValueError(
            f"member {name!r}: shape {shape} of {dtype} needs {count * dtype.itemsize} bytes, "
            f"the file holds {len(data)}"
        )
    arr = np.frombuffer(data, dtype=dtype, count=count)
    arr = arr.reshape(shape, order="F" if fortran else "C")
    return np.array(arr, dtype=dtype.newbyteorder("="), order="C")


def load_npz(
    path, max_bytes: int = MAX_BYTES, max_entries: int = MAX_ENTRIES
) -> dict[str, np.ndarray]:
    """Load a .npz without ever unpickling, within the limits of the module docstring.

    A missing file raises OSError; a corrupt, oversized or foreign file raises ValueError.
    """
    data = read_regular_file(path, max_bytes)
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            infos = zf.infolist()
            if len(infos) > max_entries:
                raise ValueError(f"{len(infos)} members, over the limit of {max_entries}")
            total, names = 0, set()
            for info in infos:
                total += info.file_size
                if not info.filename.endswith(".npy") or info.is_dir():
                    raise ValueError(f"member {info.filename!r} is not a .npy array")
                if info.filename in names:
                    raise ValueError(f"member {info.filename!r} appears twice")
                names.add(info.filename)
                if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                    raise ValueError(f"member {info.filename!r}: unsupported compression")
            if total > max_bytes:
                raise ValueError(
                    f"members hold {total} bytes uncompressed, over the {max_bytes}-byte limit"
                )
            out = {}
            for info in infos:
                with zf.open(info) as member:
                    raw = member.read(info.file_size + 1)
                if len(raw) != info.file_size:
                    raise ValueError(f"member {info.filename!r} is not the size it declares")
                out[info.filename[: -len(".npy")]] = _read_npy(info.filename, raw)
            return out
    except (
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
        NotImplementedError,
        RuntimeError,
        EOFError,
        OSError,
        ValueError,
        KeyError,
        TypeError,
        SyntaxError,
        RecursionError,
        zlib.error,
    ) as exc:
        raise ValueError(f"{path}: not a readable navbot .npz file ({exc})") from exc
