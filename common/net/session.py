"""The session handshake: a coordinator claims a pair with a fresh epoch and the
description of its run; each agent compares it with its own and joins, or refuses —
another coordinator holds the pair, or the two ends would not run the same scenario
(the first differing key is named)."""

from __future__ import annotations

import msgpack

from common.core.errors import ConfigError

__all__ = [
    "PairClaimedError",
    "ScenarioMismatchError",
    "describe",
    "first_difference",
    "join_reply",
]


class PairClaimedError(ConfigError):
    """Another live coordinator holds the pair."""


class ScenarioMismatchError(ConfigError):
    """The two ends of a pair would not run the same thing."""


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and k != "mount":
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def describe(sc, clock: str, **run) -> dict:
    """Everything that shapes the run, flat: every scenario key (but its name and
    description), the clock, and ``run`` (base model, and in the decentralized mode
    the scheme, variant, law and planner the robot runs)."""
    d = {k: v for k, v in _flatten(sc.to_dict()).items() if k not in ("name", "description")}
    d["run.clock"] = clock
    d.update({f"run.{k}": v for k, v in run.items() if v is not None})
    return d


def first_difference(mine: dict, theirs: dict) -> str | None:
    """The first of ``mine``'s keys whose value ``theirs`` does not share, as a line."""
    for key, value in mine.items():
        other = theirs.get(key, "<missing>")
        if other != value:
            return f"{key} = {other!r} at the coordinator, {value!r} at the agent"
    return None


def join_reply(ok: bool, reason: str = "") -> bytes:
    return msgpack.packb({"ok": ok, "reason": reason}, use_bin_type=True)
