"""The network of a run: the mode, the estimator, the seed, the watchdog and one fault
model per link (:func:`common.assembly.network.network_config` reads it from a scenario)."""

from __future__ import annotations

from dataclasses import dataclass

from common.core.fields import Params
from common.net.faults import FaultyLink, link_seed

__all__ = ["NetworkConfig", "make_link"]


@dataclass(frozen=True)
class NetworkConfig:
    mode: str
    estimator: str
    seed: int
    watchdog: float
    query_retry: float
    links: dict  # link name -> FaultSpec
    estimator_params: Params  # the estimator's own section, [network.NAME]
    predicts: bool  # the estimator predicts through the delay (not the plain receiver)
    sensing: str = "network"  # decentralized online: network or camera

    @property
    def plain(self) -> bool:
        """Nothing between the robots but a perfect wire, and a central unit."""
        return (
            self.mode == "centralized"
            and not self.predicts
            and not any(s.active for s in self.links.values())
        )

    @property
    def central(self) -> bool:
        """A central unit closes both loops (plain or through faulted links)."""
        return self.mode == "centralized"

    def to_dict(self) -> dict:
        return {
            "mode": self.mode,
            "estimator": self.estimator,
            "seed": self.seed,
            "watchdog": self.watchdog,
            "links": {k: v.to_dict() for k, v in self.links.items() if v.active},
            **({"sensing": self.sensing} if self.sensing != "network" else {}),
        }


def make_link(cfg: NetworkConfig, name: str, pair: str = "") -> FaultyLink:
    """The seeded faulted link ``name`` (its own random stream)."""
    return FaultyLink(cfg.links[name], link_seed(cfg.seed, name, pair))
