"""The network of a scenario: the mode, the estimator, the seed, the watchdog and one
fault model per link (``[network]`` and ``[faults]`` with ``LINK:key=value`` overrides)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from common.core.errors import ConfigError, clip
from common.net.faults import LINKS, FaultyLink, fault_parameters, fault_spec, link_seed

__all__ = ["NetworkConfig", "make_link", "network_config"]


@dataclass(frozen=True)
class NetworkConfig:
    mode: str
    estimator: str
    seed: int
    watchdog: float
    query_retry: float
    links: dict  # link name -> FaultSpec
    kf_q_arm: float
    kf_q_base: float
    kf_q_ee: float
    sensing: str = "network"  # decentralized online: network or camera

    @property
    def plain(self) -> bool:
        """Nothing between the robots but a perfect wire, and a central unit."""
        return (
            self.mode == "centralized"
            and self.estimator == "none"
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


def network_config(sc) -> NetworkConfig:
    """The network of a scenario: ``[network]`` and ``[faults]`` with per-link overrides
    ``LINK:key=value``."""
    f = sc.faults
    keys = tuple(name for name, *_ in fault_parameters())  # declared once, in FaultSpec
    base = fault_spec()(**{k: getattr(f, k) for k in keys})
    links = dict.fromkeys(LINKS, base)
    for item in f.links:
        shown = clip(repr(item))
        try:
            name, rest = item.split(":", 1)
            key, value = rest.split("=", 1)
        except ValueError:
            raise ConfigError(f"faults.links: expected 'LINK:key=value', got {shown}") from None
        name, key = name.strip(), key.strip()
        if name not in LINKS:
            raise ConfigError(f"faults.links: unknown link {clip(repr(name))} in {shown} "
                              f"(links: {', '.join(LINKS)})")  # fmt: skip
        if key not in keys:
            raise ConfigError(f"faults.links: unknown key {clip(repr(key))} in {shown} "
                              f"(keys: {', '.join(keys)})")  # fmt: skip
        try:
            x = float(value)
        except ValueError:
            raise ConfigError(f"faults.links: {name}:{key} takes a number, got "
                              f"{clip(repr(value.strip()))}") from None  # fmt: skip
        links[name] = replace(links[name], **{key: x})
    n = sc.network
    return NetworkConfig(
        n.mode, n.estimator, n.seed, n.watchdog, n.query_retry, links,
        n.kf_q_arm, n.kf_q_base, n.kf_q_ee, n.sensing,
    )  # fmt: skip


def make_link(cfg: NetworkConfig, name: str, pair: str = "") -> FaultyLink:
    """The seeded faulted link ``name`` (its own random stream)."""
    return FaultyLink(cfg.links[name], link_seed(cfg.seed, name, pair))
