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
    "MAX_COMMAND",
    "MODES",
    "SCHEMA_VERSION",
    "ArmCommand",
    "ArmState",
    "BaseCommand",
    "BaseState",
    "DecodeError",
    "EEState",
    "PhaseState",
    "command_message",
    "decode",
    "encode",
    "now_ns",
]

SCHEMA_VERSION = 2  # 2: a base's command and state carry its model's own components (u)
MAX_COMMAND = 6  # components of a base's command at most (a planar twist and more)
MAX_PAYLOAD = 4096  # bytes; the largest valid message is a few hundred
MODES = ("run", "tick", "stop", "shutdown")
"""Command modes: ``run`` apply this velocity; ``tick`` (decentralized lockstep) advance
one tick under your own law; ``stop`` zero velocity; ``shutdown`` exit."""
_MAX_INT = 2**62


class DecodeError(ValueError):
    """A received payload is not a valid message of the expected type."""


_OFFSET_NS = 0  # fault injection: this process's clock shifted (``--clock-offset``)


def set_clock_offset(seconds: float) -> None:
    """Shift this process's message clock by ``seconds`` (a skewed host, to study it)."""
    global _OFFSET_NS
    _OFFSET_NS = round(float(seconds) * 1e9)


def now_ns() -> int:
    """Wall-clock timestamp (ns since the epoch) put in every message."""
    return time.time_ns() + _OFFSET_NS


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
    u: tuple = ()  # the command applied during the last tick, its model's own components
    phase: int = 1  # the base controller's phase during the last tick (decentralized)
    TYPE = "base_state"


@dataclass(frozen=True)
class EEState(_Header):
    """Decentralized: what the arm tells the base of its end effector each tick."""

    px: float = 0.0
    py: float = 0.0
    theta: float = 0.0  # atan2(aey, aex)
    vx: float = 0.0  # Jp q̇
    vy: float = 0.0
    theta_dot: float = 0.0  # θ̇d (4.29)
    qdot_norm: float = 0.0
    commanded: int = 1  # 1 when θd is defined (r >= r_min)
    TYPE = "ee_state"


@dataclass(frozen=True)
class PhaseState(_Header):
    """Decentralized: the base's phase each tick, and the agreed meeting point once
    switched (``switched`` = 0 or 1)."""

    switched: int = 0
    hold_x: float = 0.0
    hold_y: float = 0.0
    TYPE = "base_phase"


@dataclass(frozen=True)
class ArmCommand(_Header):
    qdot: tuple = ()
    mode: str = "run"
    TYPE = "arm_cmd"


@dataclass(frozen=True)
class BaseCommand(_Header):
    u: tuple = ()  # the base model's own components (common.base.model.BaseModel.command)
    mode: str = "run"
    phase: int = 1  # the scheme's phase the command belongs to (the base reports it back)
    TYPE = "base_cmd"


_TYPES = {
    cls.TYPE: cls for cls in (ArmState, BaseState, ArmCommand, BaseCommand, EEState, PhaseState)
}


@dataclass
class _Spec:
    vectors: dict = field(default_factory=dict)  # name -> length (None: any, set by decoder)
    scalars: tuple = ()
    strings: dict = field(default_factory=dict)  # name -> allowed values
    flags: dict = field(default_factory=dict)  # name -> allowed small integers


_SPECS = {
    "arm_state": _Spec(vectors={"q": None, "qdot": None}),
    "base_state": _Spec(vectors={"pose": 3, "u": None}, flags={"phase": (1, 2)}),
    "arm_cmd": _Spec(vectors={"qdot": None}, strings={"mode": MODES}),
    "base_cmd": _Spec(vectors={"u": None}, strings={"mode": MODES}, flags={"phase": (1, 2)}),
    "ee_state": _Spec(
        scalars=("px", "py", "theta", "vx", "vy", "theta_dot", "qdot_norm"),
        flags={"commanded": (0, 1)},
    ),
    "base_phase": _Spec(scalars=("hold_x", "hold_y"), flags={"switched": (0, 1)}),
}


def encode(msg) -> bytes:
    """msgpack of a message dataclass, floats as float64 (bit-exact round trip)."""
    d = {"schema": SCHEMA_VERSION, "type": msg.TYPE}
    for k, val in msg.__dict__.items():
        d[k] = list(val) if isinstance(val, tuple) else val
    return msgpack.packb(d, use_bin_type=True)


_KNOWN = {
    t: frozenset(("schema", "type", "sender", "seq", "tick", "stamp", *spec.vectors,
                  *spec.scalars, *spec.strings, *spec.flags))
    for t, spec in _SPECS.items()
}  # fmt: skip
_FLOAT = frozenset((float,))


def _numbers(v: list, name: str) -> tuple:
    """The finite numbers of list ``v`` as floats (msgpack's float64s, the usual case,
    checked without a Python loop; integers taken, booleans refused)."""
    if set(map(type, v)) <= _FLOAT:
        if all(map(math.isfinite, v)):
            return tuple(v)
        raise DecodeError(f"field {name!r} must hold finite numbers")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise DecodeError(f"field {name!r} must hold finite numbers")
        out.append(float(x))
    return tuple(out)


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

    ``nq``: the number of joints arm vectors must have, or the number of components of a
    base's command ``u`` (its model's :attr:`~common.base.model.BaseModel.command`; None:
    1 to :data:`MAX_COMMAND`). Raises :class:`DecodeError`.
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
    extra = d.keys() - _KNOWN[expected.TYPE]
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
        most = MAX_COMMAND if name == "u" else 64
        if not isinstance(v, list) or (want is not None and len(v) != want) or len(v) > most:
            raise DecodeError(f"field {name!r} must be a list of {want or f'≤ {most}'} numbers")
        if not v and name == "u":
            raise DecodeError("field 'u' must hold at least one number")
        fields[name] = _numbers(v, name)
    for name in spec.scalars:
        fields[name] = _float(d, name)
    for name, allowed in spec.strings.items():
        v = d.get(name)
        if not isinstance(v, str) or v not in allowed:
            raise DecodeError(f"field {name!r} must be one of {allowed}, got {v!r}")
        fields[name] = v
    for name, allowed in spec.flags.items():
        v = d.get(name)
        if isinstance(v, bool) or not isinstance(v, int) or v not in allowed:
            raise DecodeError(f"field {name!r} must be one of {allowed}, got {v!r}")
        fields[name] = v
    return expected(**fields)


def command_message(role: str, seq: int, tick: int, cmd, mode: str, nq: int):
    """The coordinator's command to ``role`` for ``tick``: the controller's ``cmd``, or
    zero velocity (and phase 1) when it is None."""
    if role == "arm":
        qdot = tuple(cmd.qdot.tolist()) if cmd is not None else (0.0,) * nq
        return ArmCommand("coordinator", seq, tick, now_ns(), qdot, mode)
    u = tuple(float(x) for x in cmd.u) if cmd is not None else (0.0,) * nq
    phase = int(cmd.phase) if cmd is not None else 1
    return BaseCommand("coordinator", seq, tick, now_ns(), u, mode, phase)
