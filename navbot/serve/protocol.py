"""The navbot serve wire protocol: JSON objects, one per line, over TCP.

Every request is one UTF-8 JSON object ending in ``\\n`` with an ``"op"`` and optional
``"id"`` (any JSON scalar, echoed in the reply). Every request gets exactly one reply line,
in order: ``{"ok": true, ...}`` or ``{"ok": false, "error": CODE, "message": TEXT}``.
The first request of a connection is ``hello`` with the protocol version ``"v"``;
a client of another major version is refused. See docs/readme/serve.md for every op.

This module holds what both sides agree on: the version, the error codes, line
decoding and the field checks. It knows nothing of sockets or brains.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np

__all__ = [
    "PROTOCOL_VERSION",
    "ERRORS",
    "OPS",
    "ProtocolError",
    "decode_request",
    "encode",
    "check_version",
    "jsonable",
]

PROTOCOL_VERSION = "1.1"
"""major.minor; a server serves every minor version of its major version"""

OPS = (
    "hello",
    "create",
    "load",
    "act",
    "reward",
    "reward_act",
    "act_batch",
    "reward_batch",
    "plan",
    "explain",
    "stats",
    "save",
    "close",
)

ERRORS = {
    "malformed": "the line is not a UTF-8 JSON object",
    "too_large": "the line is longer than the server's max_message_bytes",
    "rate_limited": "more requests than the server's max_rate allows; retry later",
    "version": "the client speaks another major protocol version",
    "unauthorized": "the token is missing or wrong",
    "hello_required": "the first request of a connection must be hello",
    "unknown_op": "op is not one of the protocol's operations",
    "bad_request": "a field is missing, unknown or of the wrong type",
    "bad_value": "the brain refused a value (shape, range, NaN, no pending act...)",
    "no_brain": "no brain is open on this connection, or none of that name exists",
    "exists": "a brain of that name exists with other spaces or config",
    "limit": "a server limit (brains, agents) is reached",
    "unsupported": "this navbot cannot do that (for example plan without a planner)",
    "no_store": "the server was started without a --dir to save brains in",
    "internal": "a server bug; the brain is left as it was before the request",
}
"""every error code a reply can carry, with its meaning"""

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$")
_MAX_AGENT_CHARS = 64


class ProtocolError(Exception):
    """A request refused with an error ``code`` (a key of ERRORS) and a message."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


def _no_constants(name: str):
    raise ValueError(f"{name} is not JSON")


# one decoder and one encoder for every line (json.loads/dumps with options build new ones)
_decode = json.JSONDecoder(parse_constant=_no_constants).decode
_encode = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def decode_request(line: bytes) -> dict:
    """Parse one request line (without its newline) into a dict with a str ``op``."""
    try:
        msg = _decode(line.decode())  # UTF-8 only (json.loads would also take UTF-16/32)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError and UnicodeDecodeError
        text = str(exc)
        raise ProtocolError("malformed", f"not a JSON line: {text[:200]}") from None
    if not isinstance(msg, dict):
        raise ProtocolError("malformed", f"a request must be a JSON object, got {_kind(msg)}")
    op = msg.get("op")
    if not isinstance(op, str):
        raise ProtocolError("bad_request", f"a request needs a string 'op', got {op!r:.80}")
    return msg


def encode(obj: dict) -> bytes:
    """One reply line; numpy values become plain JSON, NaN/inf are refused."""
    return _encode(obj).encode() + b"\n"


def jsonable(value):
    """``value`` with numpy arrays and scalars turned into lists, ints and floats."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def check_version(v) -> str:
    """Refuse a version string of another major version (or no version at all)."""
    if not isinstance(v, str) or not re.fullmatch(r"\d+\.\d+", v):
        raise ProtocolError(
            "version", f"hello needs 'v' as 'major.minor' (this server speaks {PROTOCOL_VERSION})"
        )
    if v.split(".")[0] != PROTOCOL_VERSION.split(".")[0]:
        raise ProtocolError(
            "version",
            f"protocol version {v} is not supported: this server speaks "
            f"{PROTOCOL_VERSION} (major version {PROTOCOL_VERSION.split('.')[0]})",
        )
    return v


def _kind(x) -> str:
    return "null" if x is None else type(x).__name__


# -- field checks: each raises ProtocolError("bad_request", ...) naming the field ------------
def check_fields(msg: dict, allowed: frozenset, required: tuple = ()) -> None:
    unknown = [k for k in msg if k not in allowed]
    if unknown:
        raise ProtocolError(
            "bad_request",
            f"{msg['op']}: unknown field(s) {sorted(unknown)[:5]}; expected some of "
            f"{sorted(allowed)}",
        )
    for k in required:
        if k not in msg:
            raise ProtocolError("bad_request", f"{msg['op']}: missing field {k!r}")


def brain_name(value, field: str = "name") -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise ProtocolError(
            "bad_request",
            f"{field} must be 1-64 characters of letters, digits, '_', '.', '-' "
            f"(not starting with '.' or '-'), got {value!r:.80}",
        )
    return value


def agent(value, field: str = "agent"):
    """A client agent id: an int or a short str."""
    if value.__class__ is int:
        return value
    if isinstance(value, str) and len(value) <= _MAX_AGENT_CHARS:
        return value
    raise ProtocolError(
        "bad_request",
        f"{field} must be an int or a string of at most {_MAX_AGENT_CHARS} characters, "
        f"got {value!r:.80}",
    )


def agents(value, n: int, field: str = "agents") -> list:
    if not isinstance(value, list):
        raise ProtocolError("bad_request", f"{field} must be a list of ids, got {_kind(value)}")
    if len(value) != n:
        raise ProtocolError("bad_request", f"{field} has {len(value)} ids for {n} entries")
    classes = set(map(type, value))
    if classes <= _INT or (
        classes <= _ID and all(len(a) <= _MAX_AGENT_CHARS for a in value if a.__class__ is str)
    ):
        return value
    return [agent(a, field) for a in value]  # raises, naming the first bad id


def flag(value, field: str):
    if value is True or value is False:
        return value
    raise ProtocolError("bad_request", f"{field} must be true or false, got {value!r:.80}")


_NUM = frozenset({int, float})
_INT = frozenset({int})
_ID = frozenset({int, str})


def _bad_number(values, field: str):
    for x in values:
        if x.__class__ not in _NUM:
            raise ProtocolError("bad_request", f"{field} must hold numbers, got {x!r:.80}")
    raise ProtocolError("bad_request", f"{field} must hold finite numbers, got {values!r:.80}")


def _floats(value, field: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (OverflowError, ValueError):  # an integer too large for a float
        _bad_number([], field)
    if not np.isfinite(arr).all():  # 1e999 parses as inf
        raise ProtocolError("bad_request", f"{field} must hold finite numbers, got {value!r:.80}")
    return arr


def vector(value, field: str) -> np.ndarray:
    """A flat non-empty list of finite numbers (JSON booleans are not numbers), as float64."""
    if value.__class__ is not list or not value:
        raise ProtocolError(
            "bad_request", f"{field} must be a non-empty list of numbers, got {value!r:.80}"
        )
    if not set(map(type, value)) <= _NUM:
        _bad_number(value, field)
    return _floats(value, field)


def matrix(value, field: str) -> np.ndarray:
    """A non-empty list of equally long, non-empty number lists, as an (n, d) float64 array."""
    if value.__class__ is not list or not value:
        raise ProtocolError(
            "bad_request", f"{field} must be a non-empty list of number lists, got {value!r:.80}"
        )
    for i, row in enumerate(value):
        if row.__class__ is not list or not row:
            raise ProtocolError(
                "bad_request", f"{field}[{i}] must be a non-empty list of numbers, got {row!r:.80}"
            )
    width = len(value[0])
    if any(len(row) != width for row in value):
        raise ProtocolError("bad_request", f"{field} rows differ in length")
    if not {x.__class__ for row in value for x in row} <= _NUM:
        _bad_number([x for row in value for x in row], field)
    return _floats(value, field)


def number(value, field: str) -> float:
    """A finite number (JSON booleans are not numbers), as a float."""
    if value.__class__ is float:
        if math.isfinite(value):
            return value
    elif value.__class__ is int and -(2**1023) < value < 2**1023:
        return float(value)
    raise ProtocolError("bad_request", f"{field} must be a finite number, got {value!r:.80}")


def flags(value, n: int, field: str):
    """A bool, or a list of n bools."""
    if value is True or value is False:
        return value
    if value.__class__ is list and len(value) == n and all(v is True or v is False for v in value):
        return np.array(value, dtype=bool)
    raise ProtocolError(
        "bad_request", f"{field} must be true/false or a list of {n} booleans, got {value!r:.80}"
    )


def optional_dict(value, field: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ProtocolError("bad_request", f"{field} must be an object, got {_kind(value)}")
    return value
