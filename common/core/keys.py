"""Every Zenoh key expression of the project, namespaced by pair id.

A *pair* is one arm and one base with their coordinator; several pairs share a Zenoh
network without crosstalk because every key starts with ``rendezvous/<pair>/``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from common.core.errors import ConfigError

__all__ = ["ROLES", "Keys", "validate_pair"]

ROOT = "rendezvous"
ROLES = ("arm", "base")
# a certificate's common name is at most 64 characters (RFC 5280) and the longest the
# project issues is "coordinator.<pair>": 12 + 52
PAIR_MAX = 52
_PAIR_RE = re.compile(rf"^[A-Za-z0-9_\-]{{1,{PAIR_MAX}}}$")


def validate_pair(pair: str) -> str:
    """A pair id is 1–52 letters, digits, ``_`` or ``-`` (no Zenoh wildcards or ``/``;
    52 so that every certificate name of the pair fits X.509's 64 characters)."""
    if not isinstance(pair, str) or not _PAIR_RE.match(pair):
        raise ConfigError(f"pair id must be 1-{PAIR_MAX} letters, digits, '_' or '-'; got {pair!r}")
    return pair


@dataclass(frozen=True)
class Keys:
    """The key expressions of one pair."""

    pair: str

    def __post_init__(self):
        validate_pair(self.pair)

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.pair}"

    def state(self, role: str) -> str:
        """Where agent ``role`` publishes its state every tick."""
        return f"{self.prefix}/{role}/state"

    def command(self, role: str) -> str:
        """Where the coordinator publishes agent ``role``'s commands."""
        return f"{self.prefix}/{role}/cmd"

    def alive(self, role: str) -> str:
        """Liveliness token of agent ``role`` (arm or base)."""
        return f"{self.prefix}/{role}/alive"

    @property
    def alive_any(self) -> str:
        """Liveliness of both agents of the pair."""
        return f"{self.prefix}/*/alive"

    def coordinator_alive(self, epoch: int) -> str:
        """Liveliness token of the coordinator of session ``epoch``."""
        return f"{self.prefix}/coordinator/alive/{epoch:016x}"

    @property
    def coordinator_alive_any(self) -> str:
        return f"{self.prefix}/coordinator/alive/*"

    @staticmethod
    def epoch_of(key: str) -> int | None:
        """The epoch of a coordinator liveliness key."""
        try:
            return int(key.rsplit("/", 1)[1], 16)
        except (IndexError, ValueError):
            return None

    def join(self, role: str) -> str:
        """Queryable of agent ``role`` on which a coordinator claims it for a session."""
        return f"{self.prefix}/{role}/join"

    def stats(self, role: str) -> str:
        """Queryable with ``role``'s transport and clock statistics."""
        return f"{self.prefix}/{role}/stats"

    def peer(self, stream: str) -> str:
        """Decentralized robot-to-robot streams: ``ee_state`` (arm → base) and
        ``base_phase`` (base → arm)."""
        return f"{self.prefix}/peer/{stream}"

    @property
    def heartbeat(self) -> str:
        """The claiming coordinator's signed heartbeat (its session's epoch)."""
        return f"{self.prefix}/coordinator/heartbeat"

    @property
    def meeting_point(self) -> str:
        """Queryable with the planned meeting point (offline scheme)."""
        return f"{self.prefix}/coordinator/meeting_point"

    def role_of(self, key: str) -> str | None:
        """The role a key of this pair belongs to (``rendezvous/<pair>/<role>/...``)."""
        parts = key.split("/")
        if len(parts) >= 4 and parts[0] == ROOT and parts[1] == self.pair:
            return parts[2]
        return None
