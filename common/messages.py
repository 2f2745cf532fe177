"""Wire messages: msgpack maps with a schema version, sender, sequence number, tick and
a timestamp. Decoding validates types, lengths and finiteness and raises
:class:`DecodeError`; the receiver counts and drops a bad message, it never acts on it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import msgpack

__all__ = [
    "MODES",
    "SCHEMA_VERSION",
    "ArmCommand",
    "ArmState",
    "BaseCommand",
    "BaseState",
    "DecodeError",
    "decode",
    "encode",
    "now_ns",
]

SCHEMA_VERSION = 1
MAX_PAYLOAD = 4096  # bytes; the largest valid message is a few hundred
MODES = ("run", "stop", "shutdown")
_MAX_INT = 2**62


class DecodeError(ValueError):
    """A received payload is not a valid message of the expected type."""


def now_ns() -> int:
    """Wall-clock timestamp (ns since the epoch) put in every message."""
    return time.time_ns()


@dataclass(frozen=True)
class _Header:
    sender: str
    seq: int
    tick: int
    stamp: int


@dataclass(frozen=True)
class ArmState(_Header):
    q: tuple = ()
    qdot: tuple = ()  # the velocity applied during the last tick
    TYPE = "arm_state"


@dataclass(frozen=True)
class BaseState(_Header):
    pose: tuple = ()  # x, y, θ
    v: float = 0.0
    w: float = 0.0
    TYPE = "base_state"


@dataclass(frozen=True)
class ArmCommand(_Header):
    qdot: tuple = ()
    mode: str = "run"
    TYPE = "arm_cmd"


@dataclass(frozen=True)
class BaseCommand(_Header):
    v: float = 0.0
    w: float = 0.0
    steer: float = 0.0
    mode: str = "run"
    TYPE = "base_cmd"


_TYPES = {cls.TYPE: cls for cls in (ArmState, BaseState, ArmCommand, BaseCommand)}


@dataclass
class _Spec:
    vectors: dict = field(default_factory=dict)  # name -> length (None: any, set by decoder)
    scalars: tuple = ()
    strings: dict = field(default_factory=dict)  # name -> allowed values


_SPECS = {
    "arm_state": _Spec(vectors={"q": None, "qdot": None}),
    "base_state": _Spec(vectors={"pose": 3}, scalars=("v", "w")),
    "arm_cmd": _Spec(vectors={"qdot": None}, strings={"mode": MODES}),
    "base_cmd": _Spec(scalars=("v", "w", "steer"), strings={"mode": MODES}),
}


def encode(msg) -> bytes:
    """msgpack of a message dataclass, floats as float64 (bit-exact round trip)."""
    d = {"schema": SCHEMA_VERSION, "type": msg.TYPE}
    for k, val in msg.__dict__.items():
        d[k] = list(val) if isinstance(val, tuple) else val
    return msgpack.packb(d, use_bin_type=True)


def _int(d, k, lo=0):
    v = d.get(k)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v < _MAX_INT:
        raise DecodeError(f"field {k!r} must be an integer >= {lo}, got {v!r}")
    return v


def _float(d, k):
    v = d.get(k)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise DecodeError(f"field {k!r} must be a finite number, got {v!r}")
    return float(v)


def decode(payload: bytes, expected: type, nq: int | None = None):
    """Decode and validate ``payload`` as a message of class ``expected``.

    ``nq``: the number of joints arm vectors must have. Raises :class:`DecodeError`.
    """
    if not isinstance(payload, bytes | bytearray | memoryview) or len(payload) > MAX_PAYLOAD:
        raise DecodeError(f"payload must be at most {MAX_PAYLOAD} bytes")
    try:
        d = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:  # the ways msgpack fails
        raise DecodeError(f"not msgpack: {type(exc).__name__}") from None
    if not isinstance(d, dict):
        raise DecodeError("not a map")
    if d.get("schema") != SCHEMA_VERSION:
        raise DecodeError(f"schema version {d.get('schema')!r}, expected {SCHEMA_VERSION}")
    if d.get("type") != expected.TYPE:
        raise DecodeError(f"type {d.get('type')!r}, expected {expected.TYPE!r}")
    spec = _SPECS[expected.TYPE]
    known = {
        "schema",
        "type",
        "sender",
        "seq",
        "tick",
        "stamp",
        *spec.vectors,
        *spec.scalars,
        *spec.strings,
    }
    extra = set(d) - known
    if extra:
        raise DecodeError(f"unknown field {sorted(map(str, extra))[0]!r}")
    sender = d.get("sender")
    if not isinstance(sender, str) or not 0 < len(sender) <= 64:
        raise DecodeError("field 'sender' must be a short string")
    fields = {
        "sender": sender,
        "seq": _int(d, "seq"),
        "tick": _int(d, "tick"),
        "stamp": _int(d, "stamp"),
    }
    for name, length in spec.vectors.items():
        v = d.get(name)
        want = length if length is not None else nq
        if not isinstance(v, list) or (want is not None and len(v) != want) or len(v) > 64:
            raise DecodeError(f"field {name!r} must be a list of {want} numbers")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise DecodeError(f"field {name!r} must hold finite numbers")
            out.append(float(x))
        fields[name] = tuple(out)
    for name in spec.scalars:
        fields[name] = _float(d, name)
    for name, allowed in spec.strings.items():
        v = d.get(name)
        if v not in allowed:
            raise DecodeError(f"field {name!r} must be one of {allowed}, got {v!r}")
        fields[name] = v
    return expected(**fields)
