"""A scenario told as ``--set`` texts: how a process is given a scenario that is no file
(a fleet's pair, in its arm's frame) — the inverse of
:func:`~common.config.scenario.parse_override`."""

from __future__ import annotations

import json
import math

from common.core.errors import ConfigError

__all__ = ["override_texts"]


def _literal(v) -> str:
    """``v`` as a TOML literal (what :func:`parse_override` reads back to the same value:
    floats by their shortest exact ``repr``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ConfigError(f"{v!r} is not a scenario's number")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string: the same escapes
    if isinstance(v, list):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_literal(x)}" for k, x in v.items()) + "}"
    raise ConfigError(f"{type(v).__name__} is not a scenario's value")


def _flat(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flat(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def override_texts(data: dict, base: dict) -> list[str]:
    """The ``--set`` texts that turn scenario table ``base`` into ``data`` (both whole
    validated tables, ``Scenario.to_dict()``): how a process is told a scenario that is
    no file — ``load_scenario(name, overrides=texts)`` gives ``data`` again, bit for bit.

    Args:
        data: the scenario wanted; base: the one the other process loads by name.

    Returns:
        ``dotted.key=value`` texts, one per key whose value differs.
    """
    have = dict(_flat(base))
    missing = object()
    return [f"{k}={_literal(v)}" for k, v in _flat(data) if have.get(k, missing) != v]
