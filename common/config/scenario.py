"""Typed, validated scenario configuration: TOML files plus ``--set key=value`` overrides.

A scenario is a nested table whose every key is declared in :data:`SCHEMA` with its
type, default and meaning; unknown keys, wrong types and wrong lengths are rejected
with one clear :class:`~common.core.errors.ConfigError` line. Scenarios shipped with the
package live in ``common/data/scenarios/NAME.toml`` and are chosen by name.

Angles may be written as numbers or as simple multiples of π (``"pi/4"``,
``"-pi/8"``, ``"2*pi/3"``).
"""

from __future__ import annotations

import copy
import math
import re
import sys
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from common.config.schema import INT_LIMIT, LIMIT, MAX_STEPS, Field, schema
from common.core.errors import ConfigError, clip
from common.core.fields import Params

__all__ = [
    "Field",
    "Scenario",
    "list_scenarios",
    "load_scenario",
    "parse_override",
    "read_toml",
    "scenario_dir",
    "scenario_from_dict",
    "to_float",
]


_PI_RE = re.compile(r"^\s*([+-])?\s*(\d+(?:\.\d*)?)?\s*\*?\s*pi\s*(?:/\s*(\d+(?:\.\d*)?))?\s*$")


def to_float(value, where: str, limit: float = LIMIT) -> float:
    """A scenario's number: a number or a simple multiple of π (``"-pi/8"``).

    Args:
        value: as read from TOML or ``--set``; where: the key, for the message;
            limit: the largest magnitude it may have.

    Returns:
        The float.

    Raises:
        ConfigError: not a number, not finite, or beyond ``limit`` (one line).
    """
    if isinstance(value, bool):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, int | float):
        x = float(value)
    elif isinstance(value, str) and (m := _PI_RE.match(value)):
        sign = -1.0 if m.group(1) == "-" else 1.0
        divisor = float(m.group(3) or 1.0)
        if divisor == 0.0:
            raise ConfigError(f"{where}: {value!r} divides by zero")
        x = sign * float(m.group(2) or 1.0) * math.pi / divisor
    else:
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(x):
        raise ConfigError(f"{where}: must be finite, got {value!r}")
    if abs(x) > limit:
        raise ConfigError(f"{where}: {value!r} is beyond ±{limit:g}, the bound of this key")
    return x


def _to_int(value, field: Field, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where}: expected an integer, got {value!r}")
    if field.minimum is not None and value < field.minimum:
        raise ConfigError(f"{where}: must be >= {field.minimum:g}, got {value}")
    top = INT_LIMIT if field.maximum is None else field.maximum
    if value > top or value < -top:
        raise ConfigError(f"{where}: {value} is beyond {top:,}, the bound of this key")
    return value


def _check(field: Field, value, where: str):
    k = field.kind
    top = LIMIT if field.maximum is None else field.maximum
    if k == "float":
        x = to_float(value, where, math.inf)
        if field.minimum is None and x < -top:
            raise ConfigError(f"{where}: must be >= {-top:g}, got {x:g}")
        if field.minimum is not None:
            if field.exclusive_minimum and not x > field.minimum:
                raise ConfigError(f"{where}: must be > {field.minimum:g}, got {x:g}")
            if not field.exclusive_minimum and x < field.minimum:
                raise ConfigError(f"{where}: must be >= {field.minimum:g}, got {x:g}")
        if x > top:
            raise ConfigError(f"{where}: must be <= {top:g}, got {x:g}")
        return x
    if k == "int":
        return _to_int(value, field, where)
    if k == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if k == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        if field.choices and value not in field.choices:
            raise ConfigError(f"{where}: must be one of {', '.join(field.choices)}; got {value!r}")
        return value
    if k == "strs":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{where}: expected a list of strings, got {value!r}")
        return list(value)
    if k in ("floats", "ints"):
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if field.length is not None and len(value) != field.length:
            raise ConfigError(f"{where}: expected {field.length} values, got {len(value)}")
        if k == "ints":
            if any(isinstance(v, bool) or not isinstance(v, int) for v in value):
                raise ConfigError(f"{where}: expected integers, got {value!r}")
            return [_to_int(v, field, where) for v in value]
        return [to_float(v, where, top) for v in value]
    if k == "vec3s":
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list of [x, y, z], got {value!r}")
        out = []
        for v in value:
            if not isinstance(v, list) or len(v) != 3:
                raise ConfigError(f"{where}: each entry must be [x, y, z], got {v!r}")
            out.append([to_float(c, where, top) for c in v])
        return out
    if k == "obstacles":
        from common.world.obstacles import parse_obstacles

        return parse_obstacles(value, where)
    if k == "mount":
        if isinstance(value, str):
            if value not in ("thesis-incline", "flat"):
                raise ConfigError(
                    f"{where}: must be thesis-incline, flat or a table; got {value!r}"
                )
            return value
        if isinstance(value, dict):
            extra = set(value) - {"rpy", "xyz"}
            if extra:
                raise ConfigError(f"{where}: unknown key {sorted(extra)[0]!r} (use rpy, xyz)")
            out = {}
            for key in ("rpy", "xyz"):
                v = value.get(key, [0.0, 0.0, 0.0])
                if not isinstance(v, list) or len(v) != 3:
                    raise ConfigError(f"{where}.{key}: expected 3 values, got {v!r}")
                out[key] = [to_float(c, f"{where}.{key}", top) for c in v]
            return out
        raise ConfigError(f"{where}: must be thesis-incline, flat or a table; got {value!r}")
    raise AssertionError(k)  # pragma: no cover - schema bug


def _defaults(schema: dict) -> dict:
    return {
        k: (_defaults(v) if isinstance(v, dict) else copy.deepcopy(v.default))
        for k, v in schema.items()
    }


# keys a release removed, and what replaced them (one line instead of "unknown key")
RETIRED = {
    "success.xy_tolerance": "success.meet_xy (one verdict, 'met', since 2026-12-20)",
    "success.offline_xy_tolerance": "success.meet_xy (one verdict, 'met', since 2026-12-20)",
    "success.heading_tolerance": "success.meet_heading (one verdict, 'met', since 2026-12-20)",
}


# keys that moved into their behaviour's own section, and where they are now: an old
# scenario file still runs, with one line on stderr per key (a saved run, silently)
MOVED = {
    "arm_control.task_K": ("arm_control.task-space.K",),
    "arm_control.task_damping": ("arm_control.task-space.damping",),
    "arm_control.k_z": ("arm_control.z-nullspace.k_z",),
    "arm_control.k_q": ("arm_control.z-nullspace.k_q",),
    "arm_control.K": ("arm_control.redundancy.K",),
    "arm_control.k_H": ("arm_control.redundancy.k_H",),
    "arm_control.K_q": ("arm_control.joint-tracking.K_q",),
    "objective.barrier_k": ("objective.joint-limit-barrier.k", "objective.obstacle-barrier.k"),
    "objective.barrier_eps": ("objective.joint-limit-barrier.eps",),
    "objective.k_J": ("objective.joint-limit-penalty.k_J",),
    "objective.obstacles": ("objective.obstacle-barrier.obstacles",),
    "objective.obstacle_eps": ("objective.obstacle-barrier.eps",),
    "network.kf_q_arm": ("network.kf.q_arm",),
    "network.kf_q_base": ("network.kf.q_base",),
    "network.kf_q_ee": ("network.kf.q_ee",),
    "base_control.k": ("base_control.unicycle.k",),
    "base_control.arrive_xy": ("base_control.unicycle.arrive_xy",),
    "base_control.arrive_heading": ("base_control.unicycle.arrive_heading",),
    "base_control.car_speed": ("base_control.car.speed",),
    "base_control.car_k": ("base_control.car.k",),
    "base_control.car_eps": ("base_control.car.eps",),
    "base_control.car_steer_max": ("base_control.car.steer_max",),
    "base_control.car_redecide": ("base_control.car.redecide",),
}
_TOLD: set = set()


def _moved(where: str, value, dst_root: dict, notice: bool) -> None:
    """Set the new keys of the moved key ``where`` (validated there), telling once."""
    new = MOVED[where]
    if notice and where not in _TOLD:
        _TOLD.add(where)
        print(f"rendezvous: {where} is deprecated: write {' and '.join(new)} "
              "(the key moved into its behaviour's own section)", file=sys.stderr)  # fmt: skip
    for dotted in new:
        nested = value
        for part in reversed(dotted.split(".")):
            nested = {part: nested}
        _merge(dst_root, nested, schema(), "", notice)


def _merge(dst: dict, src: dict, schema: dict, prefix: str, notice: bool = True,
           root: dict | None = None) -> None:  # fmt: skip
    root = dst if root is None else root
    for key, value in src.items():
        where = f"{prefix}{key}"
        if where in RETIRED:
            raise ConfigError(f"{where} is no longer a key: use {RETIRED[where]}")
        if where in MOVED:
            _moved(where, value, root, notice)
            continue
        if key not in schema:
            known = ", ".join(sorted(schema))
            raise ConfigError(f"unknown key {where!r} (known here: {known})")
        spec = schema[key]
        if isinstance(spec, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}: expected a table, got {value!r}")
            _merge(dst[key], value, spec, where + ".", notice, root)
        else:
            dst[key] = _check(spec, value, where)


class Section:
    """Attribute access to one validated table of a scenario."""

    def __init__(self, data: dict):
        self._data = data

    def __getattr__(self, name):
        if name.startswith("_"):  # not a key (and _data before it is set: unpickling)
            raise AttributeError(name)
        try:
            v = self._data[name]
        except KeyError:
            raise AttributeError(name) from None
        return Section(v) if isinstance(v, dict) else v

    def __getitem__(self, name):
        return getattr(self, name)

    def to_dict(self) -> dict:
        return copy.deepcopy(self._data)


class Scenario(Section):
    """A validated scenario; tables and keys read as attributes (``sc.task.z_f``)."""

    def __init__(self, data: dict, source: str):
        super().__init__(data)
        self.source = source

    def get(self, dotted: str):
        node = self._data
        for part in dotted.split("."):
            node = node[part]
        return node

    def params(self, section: str) -> Params:
        """The values of one behaviour's section (``arm_control.task-space``), read-only."""
        return Params(self.get(section))


def scenario_dir() -> Path:
    """Where the shipped scenarios are.

    Returns:
        The installed package's ``common/data/scenarios`` folder.
    """
    return Path(str(resources.files("common") / "data" / "scenarios"))


def list_scenarios() -> list[str]:
    """The shipped scenarios.

    Returns:
        Their names (what ``--scenario`` and :func:`load_scenario` accept), sorted.
    """
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def parse_override(text: str) -> tuple[list[str], Any]:
    """One ``--set`` override.

    Args:
        text: ``dotted.key=value``; the value a TOML literal (a bare word that is not
            TOML is taken as a string: ``arm.mount=flat``).

    Returns:
        ``(key path, value)``.

    Raises:
        ConfigError: not ``dotted.key=value``.
    """
    if "=" not in text:
        raise ConfigError(f"--set expects dotted.key=value, got {clip(repr(text))}")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set expects dotted.key=value, got {clip(repr(text))}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except RecursionError:
        raise ConfigError(f"--set {clip(key)}: the value nests too deeply") from None
    except ValueError as exc:  # an integer of more than 4300 digits (Python's own limit)
        if not isinstance(exc, tomllib.TOMLDecodeError):
            raise ConfigError(
                f"--set {clip(key)}: {clip(repr(raw))} is not a number: {exc}"
            ) from None
        raw = raw.strip()
        if not raw or any(c in raw for c in "[]{}\"'=,"):
            raise ConfigError(f"--set {clip(key)}: {clip(repr(raw))} is not a TOML value") from None
        value = raw
    return key.split("."), value


MAX_SCENARIO_BYTES = 1 << 20  # a scenario is a page of keys; a larger file is not one


def read_toml(path: Path) -> dict:
    """A TOML file read as a scenario file is: at most 1 MiB of UTF-8.

    Args:
        path: the file.

    Returns:
        Its tables.

    Raises:
        ConfigError: missing, a folder, too large, not UTF-8 or not TOML (one line).
    """
    try:
        if path.is_dir():
            raise ConfigError(f"scenario file {clip(str(path))} is a folder, not a TOML file")
        with path.open("rb") as f:
            raw = f.read(MAX_SCENARIO_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f"scenario file not found: {clip(str(path))}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read {clip(str(path))}: {exc.strerror}") from None
    if len(raw) > MAX_SCENARIO_BYTES:
        mib = MAX_SCENARIO_BYTES >> 20
        raise ConfigError(f"{path}: larger than {mib} MiB, not a scenario file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        bom16 = raw.startswith((b"\xff\xfe", b"\xfe\xff"))
        what = "UTF-16 text" if bom16 else "binary data" if b"\0" in raw[:4096] else "not UTF-8"
        raise ConfigError(
            f"{path}: not a TOML file ({what}: byte {exc.start} is not UTF-8; TOML is UTF-8 text)"
        ) from None
    try:
        return tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer beyond Python's 4300 digits
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{path}: invalid TOML: its tables or arrays nest too deeply") from None


def load_scenario(
    name: str | None = None, path: str | Path | None = None, overrides=()
) -> Scenario:
    """Build a validated scenario from defaults, a shipped name or a file, and overrides.

    Args:
        name: a shipped scenario's name (``thesis-offline``, ...), or None.
        path: a TOML file, or None (exclusive with ``name``).
        overrides: ``dotted.key=value`` strings (TOML values), applied in order.

    Returns:
        The :class:`Scenario`: every key of the schema, checked (types, bounds, choices).

    Raises:
        ConfigError: an unknown key, a bad value or an unreadable file (one line).
    """
    if name is not None and path is not None:
        raise ConfigError("give either a scenario name or a config file, not both")
    data = _defaults(schema())
    source = "defaults"
    if name is not None:
        p = scenario_dir() / f"{name}.toml"
        if not p.is_file():
            raise ConfigError(f"unknown scenario {name!r} (shipped: {', '.join(list_scenarios())})")
        _merge(data, read_toml(p), schema(), "")
        source = name
    elif path is not None:
        p = Path(path)
        _merge(data, read_toml(p), schema(), "")
        source = str(p)
    for text in overrides:
        keys, value = parse_override(text)
        nested: dict = value
        for k in reversed(keys):
            nested = {k: nested}
        _merge(data, nested, schema(), "")
    _validate_cross(data)
    return Scenario(data, source)


def scenario_from_dict(data: dict, source: str) -> Scenario:
    """A scenario from a saved table, validated as a file is.

    Args:
        data: the table (a run folder's ``scenario.json``); source: where it came from.

    Returns:
        The :class:`Scenario`.

    Raises:
        ConfigError: not a table, or a key or value the schema refuses.
    """
    if not isinstance(data, dict):
        raise ConfigError("a saved scenario must be a table")
    merged = _defaults(schema())
    _merge(merged, data, schema(), "", notice=False)
    _validate_cross(merged)
    return Scenario(merged, source)


def _validate_cross(data: dict) -> None:
    window = data["task"]["heading_window"]
    if window and (len(window) != 2 or not window[0] < window[1]):
        raise ConfigError(
            f"task.heading_window: expected [] or [θ_min, θ_max] with θ_min < θ_max (rad); "
            f"got {list(window)}"
        )
    sim = data["sim"]
    steps = sim["duration"] / sim["dt"]
    if steps > MAX_STEPS:
        raise ConfigError(
            f"sim.duration / sim.dt: {sim['duration']:g} s in steps of {sim['dt']:g} s is "
            f"{steps:.3g} steps; a run takes at most {MAX_STEPS:,} (its records grow with them)"
        )
    if round(steps) < 1:
        raise ConfigError(
            f"sim.duration {sim['duration']:g} s is shorter than one step (sim.dt {sim['dt']:g} s)"
        )
    arm = data["arm"]
    if arm["urdf"] == "":
        nq = 7
        if len(arm["q0"]) != nq:
            raise ConfigError(f"arm.q0: expected {nq} values, got {len(arm['q0'])}")
        bad = [j for j in arm["active_joints"] if not 1 <= j <= nq]
        if bad:
            raise ConfigError(f"arm.active_joints: index out of range 1..{nq}: {bad}")
    if not arm["active_joints"]:
        raise ConfigError("arm.active_joints: at least one joint must be active")
    if len(set(arm["active_joints"])) != len(arm["active_joints"]):
        raise ConfigError(f"arm.active_joints: an index repeats: {arm['active_joints']}")
    if sorted(arm["active_joints"]) != arm["active_joints"]:
        raise ConfigError(
            f"arm.active_joints: list them in increasing order: {arm['active_joints']}"
        )
