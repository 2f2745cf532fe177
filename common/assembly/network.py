"""The network of a scenario: ``[network]`` and ``[faults]`` (with ``LINK:key=value``
overrides) as a :class:`~common.net.netconfig.NetworkConfig`."""

from __future__ import annotations

from dataclasses import replace

from common.control.estimators import TABLE as ESTIMATORS
from common.core.errors import ConfigError, clip
from common.core.fields import Params
from common.net.faults import LINKS, fault_parameters, fault_spec
from common.net.netconfig import NetworkConfig

__all__ = ["network_config"]


def network_config(sc) -> NetworkConfig:
    """The network of a scenario.

    Args:
        sc: the scenario: ``[network]``, the estimator's own section and ``[faults]``
            with per-link overrides ``LINK:key=value``.

    Returns:
        The :class:`~common.net.netconfig.NetworkConfig`: one fault spec per link.

    Raises:
        ConfigError: a malformed override, an unknown link or key.
    """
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
    est = ESTIMATORS.get(n.estimator)
    own = sc.params(ESTIMATORS.section_of(n.estimator)) if est.params else Params()
    return NetworkConfig(n.mode, n.estimator, n.seed, n.watchdog, n.query_retry, links, own,
                         est.predicts, n.sensing)  # fmt: skip
