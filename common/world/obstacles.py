"""Obstacles of a scenario (``[[obstacles]]``): boxes and cylinders standing on the floor
(or raised to ``z``), each a pose on the floor and a size.

A scenario's ``obstacles`` is a list of tables::

    [[obstacles]]
    name = "shelf"
    shape = "box"          # box | cylinder
    pose = [1.4, -1.0, 0.6]  # x m, y m, yaw rad of its centre on the floor
    size = [0.3, 1.2, 1.5]   # box: full lengths along its x, y and its height (m)
                             # cylinder: [radius, height] (m)
    z = 0.0                # its bottom above the floor (m; a table top: raise a slab)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.core.errors import ConfigError

__all__ = ["SHAPES", "Obstacle", "obstacles_from", "parse_obstacles"]

SHAPES = {"box": 3, "cylinder": 2}  # shape -> the numbers of its size
_KEYS = ("name", "shape", "pose", "size", "z")
_FAR = 1000.0  # m: beyond, a number is a typo, not a lab


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: ``pose = (x, y, yaw)`` of its centre on the floor, ``size`` (box:
    full lengths ``(sx, sy, sz)``; cylinder: ``(radius, height)``), its bottom ``z``
    above the floor (m)."""

    name: str
    shape: str
    pose: tuple
    size: tuple
    z: float = 0.0

    @property
    def height(self) -> float:
        return float(self.size[-1])

    @property
    def center(self) -> tuple[float, float, float]:
        """Its centre in the world (m)."""
        x, y, _ = self.pose
        return (float(x), float(y), self.z + 0.5 * self.height)


def _number(value, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    x = float(value)
    if abs(x) > _FAR:
        raise ConfigError(f"{where}: must be within ±{_FAR:g}, got {x:g}")
    if positive and not x > 0.0:
        raise ConfigError(f"{where}: must be > 0, got {x:g}")
    return x


def _numbers(value, n: int, where: str, positive: bool = False) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise ConfigError(f"{where}: expected {n} numbers, got {value!r}")
    return [_number(v, f"{where}[{i}]", positive) for i, v in enumerate(value)]


def parse_obstacles(value, where: str = "obstacles") -> list[dict]:
    """The scenario's ``obstacles`` validated, as plain tables (what ``scenario.json``
    keeps).

    Args:
        value: the list of tables as read from TOML or ``--set``.
        where: the key, for the messages.

    Returns:
        Each table with every key (``z`` defaulted to 0), numbers as floats.

    Raises:
        ConfigError: one line naming the obstacle and its key: not a list of tables, an
            unknown key or shape, a size of the wrong length or not positive, a name used
            twice.
    """
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected a list of tables ([[obstacles]]), got {value!r}")
    out, names = [], set()
    for i, ob in enumerate(value):
        here = f"{where}[{i}]"
        if not isinstance(ob, dict):
            raise ConfigError(f"{here}: expected a table, got {ob!r}")
        extra = sorted(set(ob) - set(_KEYS))
        if extra:
            raise ConfigError(f"{here}: unknown key {extra[0]!r} (known: {', '.join(_KEYS)})")
        name = ob.get("name", f"obstacle{i}")
        if not isinstance(name, str) or not 0 < len(name) <= 64:
            raise ConfigError(f"{here}.name: expected a short string, got {name!r}")
        if name in names:
            raise ConfigError(f"{here}.name: {name!r} names another obstacle too")
        names.add(name)
        shape = ob.get("shape")
        if shape not in SHAPES:
            raise ConfigError(f"{here}.shape: must be one of {', '.join(SHAPES)}; got {shape!r}")
        for key in ("pose", "size"):
            if key not in ob:
                raise ConfigError(f"{here}: {key} is missing")
        out.append({
            "name": name,
            "shape": shape,
            "pose": _numbers(ob["pose"], 3, f"{here}.pose"),
            "size": _numbers(ob["size"], SHAPES[shape], f"{here}.size", positive=True),
            "z": _number(ob.get("z", 0.0), f"{here}.z"),
        })  # fmt: skip
    return out


def obstacles_from(tables) -> tuple[Obstacle, ...]:
    """:class:`Obstacle` objects of validated tables (:func:`parse_obstacles`)."""
    return tuple(
        Obstacle(t["name"], t["shape"], tuple(t["pose"]), tuple(t["size"]), float(t["z"]))
        for t in tables
    )
