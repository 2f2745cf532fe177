"""A fleet file: stations (fixed arms, each its frame on the floor), mobile bases, a queue
of hand-over tasks and the floor's obstacles, every pair's settings from one scenario.

::

    name = "two-stations"
    scenario = "thesis-offline"   # every pair's keys start here (a shipped name, or a
                                  # TOML file beside this one)
    [fleet]
    handover_s = 2.0              # how long a hand-over holds both robots once they meet
    duration_s = 30.0             # each hand-over's run (default: the scenario's)
    separation = 0.1              # the room two bases keep between their footprints (m)
    max_wait_s = 60.0             # the longest a base waits for its way to clear (s)
    scheme = "online"             # what every hand-over runs (fleet run): online | offline
    variant = "improved"          # the online scheme's variant

    [[arms]]
    name = "west"
    at = [0.0, 0.0, 0.0]          # the arm's frame on the floor: x m, y m, yaw rad
    footprint = 0.35              # its station as other pairs' bases see it: a cylinder (m)
    set.arm.mount = "flat"        # its own keys of the scenario (arm, task, planner, ...)

    [[bases]]
    name = "b1"
    start = [2.3, -2.3, 0.6]      # on the floor: x m, y m, θ rad
    carries = ""                  # the object it starts with ("": none)
    set.base.model = "diff-drive" # its own keys (base, base_control)

    [[tasks]]
    name = "t1"
    arm = "west"
    kind = "pickup"               # pickup: the arm hands `object` to a base;
                                  # deliver: a base brings `object` to the arm
    object = "box1"
    set.task.z_f = 0.45           # the hand-over's own keys (task, approach)

    [[obstacles]]                 # on the floor, as a scenario's [[obstacles]]

Every table is checked when the file is read: one :class:`~common.core.errors.ConfigError`
line naming the entry and its key.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from common.core.errors import ConfigError, clip

__all__ = ["KINDS", "Fleet", "FleetArm", "FleetBase", "FleetTask", "fleet_dir", "load_fleet"]

KINDS = ("pickup", "deliver")
# the sections of a scenario each entry's ``set`` may hold (the rest are the fleet's own)
_SECTIONS = {
    "arms": ("arm", "task", "objective", "planner", "approach", "arm_control", "safety"),
    "bases": ("base", "base_control", "route"),
    "tasks": ("task", "approach"),
}
_KEYS = {
    "arms": ("name", "at", "footprint", "set"),
    "bases": ("name", "start", "carries", "set"),
    "tasks": ("name", "arm", "kind", "object", "set"),
}
_TOP = ("name", "description", "scenario", "fleet", "arms", "bases", "tasks", "obstacles")
_FLEET = {"handover_s": 2.0, "duration_s": None, "separation": 0.1, "max_wait_s": 60.0,
          "scheme": "online", "variant": "improved"}  # fmt: skip
_FAR = 1000.0  # m: a lab's floor, not a typo's


@dataclass(frozen=True)
class FleetArm:
    """A station: its name, its frame on the floor ``at = (x, y, yaw)``, the radius of the
    cylinder it is to the other pairs' bases, its own scenario keys."""

    name: str
    at: tuple
    footprint: float
    keys: dict


@dataclass(frozen=True)
class FleetBase:
    """A mobile base: its name, its start on the floor ``(x, y, θ)``, the object it
    starts with (None), its own scenario keys."""

    name: str
    start: tuple
    carries: str | None
    keys: dict


@dataclass(frozen=True)
class FleetTask:
    """A hand-over at ``arm``: ``pickup`` (the arm hands ``object`` to a base with none)
    or ``deliver`` (the base holding ``object`` brings it), with its own scenario keys."""

    name: str
    arm: str
    kind: str
    object: str
    keys: dict


@dataclass(frozen=True)
class Fleet:
    """A validated fleet file (:func:`load_fleet`)."""

    name: str
    description: str
    scenario: object  # the pairs' common Scenario
    arms: tuple
    bases: tuple
    tasks: tuple
    obstacles: tuple  # validated tables, on the floor
    handover_s: float
    source: str
    duration_s: float | None = None  # each hand-over's run (None: the scenario's)
    separation: float = 0.1  # the room two bases keep between their footprints (m)
    max_wait_s: float = 60.0  # the longest a base waits for its way to clear (s)
    scheme: str = "online"  # the scheme every hand-over runs (fleet run)
    variant: str = "improved"  # the online scheme's variant

    def arm(self, name: str) -> FleetArm:
        return next(a for a in self.arms if a.name == name)

    def base(self, name: str) -> FleetBase:
        return next(b for b in self.bases if b.name == name)

    def task(self, name: str) -> FleetTask:
        return next(t for t in self.tasks if t.name == name)


def _number(v, where: str, positive: bool = False) -> float:
    """A finite number within ±1000 (or a multiple of π written as a scenario's are)."""
    from common.config.scenario import to_float

    x = to_float(v, where, _FAR)
    if positive and not x > 0:
        raise ConfigError(f"{where}: must be > 0, got {x:g}")
    return x


def _pose(v, where: str) -> tuple:
    if not isinstance(v, list) or len(v) != 3:
        raise ConfigError(f"{where}: expected [x m, y m, angle rad], got {clip(repr(v))}")
    return tuple(_number(x, f"{where}[{i}]") for i, x in enumerate(v))


def _name(v, where: str) -> str:
    ok = isinstance(v, str) and 0 < len(v) <= 32 and all(c.isalnum() or c in "-_" for c in v)
    if not ok:
        raise ConfigError(f"{where}: expected a short name (letters, digits, - and _), got "
                          f"{clip(repr(v))}")  # fmt: skip
    return v


def _keys(entry: dict, kind: str, where: str, base_data: dict) -> dict:
    """An entry's ``set``: a partial scenario of the sections it may hold, each key
    checked against the scenario's schema now (one line naming the entry)."""
    from common.config.scenario import scenario_from_dict

    keys = entry.get("set", {})
    if not isinstance(keys, dict):
        raise ConfigError(f"{where}.set: expected a table of scenario keys, got {clip(repr(keys))}")
    for section in keys:
        if section not in _SECTIONS[kind]:
            allowed = ", ".join(_SECTIONS[kind])
            raise ConfigError(
                f"{where}.set.{section}: not one of this entry's sections "
                f"({allowed}); the fleet places robots and obstacles itself"
            )
    if "start" in keys.get("base", {}):
        raise ConfigError(f"{where}.set.base.start: a base's start is its own key 'start'")
    try:
        scenario_from_dict(merge(base_data, keys), where)
    except ConfigError as exc:
        raise ConfigError(f"{where}.set: {exc}") from None
    return copy.deepcopy(keys)


def merge(data: dict, *parts: dict) -> dict:
    """``data`` with each partial table of ``parts`` laid over it (a copy)."""
    out = copy.deepcopy(data)
    for part in parts:
        _over(out, part)
    return out


def _over(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _over(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def _entries(raw: dict, kind: str) -> list:
    v = raw.get(kind)
    if not isinstance(v, list) or not v:
        raise ConfigError(f"a fleet needs at least one [[{kind}]] table")
    for i, e in enumerate(v):
        if not isinstance(e, dict):
            raise ConfigError(f"{kind}[{i}]: expected a table, got {clip(repr(e))}")
        extra = sorted(set(e) - set(_KEYS[kind]))
        if extra:
            raise ConfigError(f"{kind}[{i}]: unknown key {extra[0]!r} (known: "
                              f"{', '.join(_KEYS[kind])})")  # fmt: skip
    return v


def _unique(entries, kind: str) -> None:
    seen: set = set()
    for i, e in enumerate(entries):
        if e.name in seen:
            raise ConfigError(f"{kind}[{i}].name: {e.name!r} names another of the {kind} too")
        seen.add(e.name)


def _scenario(raw: dict, folder: Path):
    from common.config.scenario import list_scenarios, load_scenario

    ref = raw.get("scenario", "thesis-offline")
    if not isinstance(ref, str) or not ref:
        raise ConfigError(f"scenario: expected a shipped scenario's name or a file, got {ref!r}")
    if ref in list_scenarios():
        sc = load_scenario(name=ref)
    else:
        sc = load_scenario(path=folder / ref)
    if sc.get("obstacles"):
        raise ConfigError(f"scenario {ref}: has obstacles of its own; a fleet's are its "
                          "[[obstacles]], on the floor")  # fmt: skip
    return sc


def _arms(raw, base_data) -> tuple:
    out = []
    for i, e in enumerate(_entries(raw, "arms")):
        where = f"arms[{i}]"
        name = _name(e.get("name", f"arm{i}"), f"{where}.name")
        at = _pose(e.get("at", [0.0, 0.0, 0.0]), f"{where}.at")
        footprint = _number(e.get("footprint", 0.35), f"{where}.footprint", positive=True)
        out.append(FleetArm(name, at, footprint, _keys(e, "arms", f"{where} {name}", base_data)))
    _unique(out, "arms")
    return tuple(out)


def _bases(raw, base_data) -> tuple:
    out = []
    for i, e in enumerate(_entries(raw, "bases")):
        where = f"bases[{i}]"
        name = _name(e.get("name", f"base{i}"), f"{where}.name")
        if "start" not in e:
            raise ConfigError(f"{where}: start is missing ([x m, y m, θ rad] on the floor)")
        carries = e.get("carries", "")
        if carries != "":
            carries = _name(carries, f"{where}.carries")
        keys = _keys(e, "bases", f"{where} {name}", base_data)
        out.append(FleetBase(name, _pose(e["start"], f"{where}.start"), carries or None, keys))
    _unique(out, "bases")
    return tuple(out)


def _tasks(raw, base_data, arms, bases) -> tuple:
    out = []
    arm_names = [a.name for a in arms]
    for i, e in enumerate(_entries(raw, "tasks")):
        where = f"tasks[{i}]"
        name = _name(e.get("name", f"task{i}"), f"{where}.name")
        arm = e.get("arm")
        if arm not in arm_names:
            raise ConfigError(f"{where}.arm: must name one of the arms ({', '.join(arm_names)}); "
                              f"got {clip(repr(arm))}")  # fmt: skip
        kind = e.get("kind", "pickup")
        if kind not in KINDS:
            raise ConfigError(f"{where}.kind: must be one of {', '.join(KINDS)}; got {kind!r}")
        obj = _name(e.get("object", name), f"{where}.object")
        out.append(FleetTask(name, arm, kind, obj, _keys(e, "tasks", f"{where} {name}", base_data)))
    _unique(out, "tasks")
    _objects(out, bases)
    return tuple(out)


def _objects(tasks, bases) -> None:
    """Each object has one source (a base that starts with it, or one pickup) and is
    delivered at most once, after its pickup in the queue."""
    source: dict = {b.carries: f"base {b.name}" for b in bases if b.carries}
    if len(source) < sum(1 for b in bases if b.carries):
        raise ConfigError("bases: two bases start with the same object")
    delivered: set = set()
    for i, t in enumerate(tasks):
        where = f"tasks[{i}] {t.name}"
        if t.kind == "pickup":
            if t.object in source:
                raise ConfigError(f"{where}: object {t.object!r} already comes from "
                                  f"{source[t.object]}")  # fmt: skip
            source[t.object] = f"task {t.name}"
        else:
            if t.object not in source:
                raise ConfigError(f"{where}: nothing brings object {t.object!r} (no base starts "
                                  "with it, no pickup before this task)")  # fmt: skip
            if t.object in delivered:
                raise ConfigError(f"{where}: object {t.object!r} is delivered twice")
            delivered.add(t.object)


def fleet_dir() -> Path:
    """Where the shipped fleets are (``common/data/fleets``)."""
    from importlib import resources

    return Path(str(resources.files("common") / "data" / "fleets"))


def load_fleet(ref: str | Path) -> Fleet:
    """A fleet from a shipped name (``two-stations``) or a TOML file.

    Raises:
        ConfigError: an unreadable file, an unknown key, a bad value (one line).
    """
    from common.config.scenario import read_toml
    from common.world.obstacles import parse_obstacles

    path = Path(ref)
    shipped = fleet_dir() / f"{ref}.toml"
    if not path.suffix and shipped.is_file():
        path = shipped
    elif not path.is_file() and not path.suffix:
        known = ", ".join(sorted(p.stem for p in fleet_dir().glob("*.toml")))
        raise ConfigError(f"unknown fleet {clip(str(ref))!r} (shipped: {known}; or a TOML file)")
    if not path.exists():
        raise ConfigError(f"fleet file not found: {clip(str(path))}")
    raw = read_toml(path)
    extra = sorted(set(raw) - set(_TOP))
    if extra:
        raise ConfigError(f"{path}: unknown key {extra[0]!r} (known: {', '.join(_TOP)})")
    sc = _scenario(raw, path.parent)
    base_data = sc.to_dict()
    opts = raw.get("fleet", {})
    if not isinstance(opts, dict) or set(opts) - set(_FLEET):
        raise ConfigError(f"fleet: a table of {', '.join(_FLEET)}, got {clip(repr(opts))}")
    handover = _number(opts.get("handover_s", _FLEET["handover_s"]), "fleet.handover_s")
    if handover < 0:
        raise ConfigError(f"fleet.handover_s: must be >= 0, got {handover:g}")
    duration = opts.get("duration_s")
    if duration is not None:
        duration = _number(duration, "fleet.duration_s", positive=True)
    separation = _number(opts.get("separation", 0.1), "fleet.separation")
    max_wait = _number(opts.get("max_wait_s", 60.0), "fleet.max_wait_s")
    if separation < 0 or max_wait < 0:
        raise ConfigError("fleet.separation and fleet.max_wait_s: must be >= 0")
    from common.core.registry import SCHEMES, VARIANTS

    scheme, variant = opts.get("scheme", "online"), opts.get("variant", "improved")
    if scheme not in SCHEMES:
        raise ConfigError(f"fleet.scheme: must be one of {', '.join(SCHEMES)}; got {scheme!r}")
    if variant not in VARIANTS:
        raise ConfigError(f"fleet.variant: must be one of {', '.join(VARIANTS)}; got {variant!r}")
    arms = _arms(raw, base_data)
    bases = _bases(raw, base_data)
    tasks = _tasks(raw, base_data, arms, bases)
    obstacles = tuple(parse_obstacles(raw.get("obstacles", []), "obstacles"))
    clash = {o["name"] for o in obstacles} & {f"station-{a.name}" for a in arms}
    if clash:
        raise ConfigError(f"obstacles: {sorted(clash)[0]!r} is the name of a station's footprint")
    name = raw.get("name", path.stem)
    description = raw.get("description", "")
    if not isinstance(name, str) or not isinstance(description, str):
        raise ConfigError("name and description: expected strings")
    return Fleet(name, description, sc, arms, bases, tasks, obstacles, handover, str(path),
                 duration, separation, max_wait, scheme, variant)  # fmt: skip
