"""Command-line arguments shared by the coordinator's commands and the agents."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = [
    "add_scenario_args",
    "add_security_args",
    "add_set_arg",
    "add_zenoh_args",
    "scenario_argv",
    "scenario_from_args",
    "security_from_args",
]


def add_scenario_args(p: argparse.ArgumentParser, default: str) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--scenario",
        metavar="NAME",
        help=f"a shipped scenario (default: {default}; list them with 'rendezvous scenarios')",
    )
    g.add_argument("--config", metavar="FILE", type=Path, help="a scenario TOML file")
    add_set_arg(
        p,
        "override one scenario key, value as a TOML literal "
        "(e.g. --set task.z_f=0.45 --set arm.active_joints=[1,2,6,7] --set task.phi_d=pi/3); "
        "repeatable",
    )
    p.set_defaults(default_scenario=default)


def add_set_arg(p: argparse.ArgumentParser, help: str) -> None:
    """``--set KEY=VALUE`` (repeatable) into ``args.overrides``."""
    p.add_argument(
        "--set", dest="overrides", metavar="KEY=VALUE", action="append", default=[], help=help
    )


def scenario_argv(name: str | None = None, config: Path | None = None, overrides=()) -> list:
    """The scenario options that make another process (a spawned agent) load the same
    scenario: ``--scenario NAME`` or ``--config FILE``, then one ``--set`` per override."""
    out = ["--config", str(config)] if config is not None else ["--scenario", name]
    for o in overrides:
        out += ["--set", o]
    return out


def scenario_from_args(args):
    from common.config.scenario import load_scenario

    if args.config is not None:
        return load_scenario(path=args.config, overrides=args.overrides)
    return load_scenario(name=args.scenario or args.default_scenario, overrides=args.overrides)


def add_zenoh_args(p: argparse.ArgumentParser, listen_help: str, connect_help: str) -> None:
    p.add_argument("--pair", default="pair0", help="pair id: namespaces every key (default pair0)")
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        type=Path,
        help="a Zenoh configuration file (client mode through a router, TLS, access control); "
        "replaces the embedded loopback peer configuration and its --listen/--connect",
    )
    p.add_argument("--listen", metavar="ENDPOINT", action="append", default=[], help=listen_help)
    p.add_argument("--connect", metavar="ENDPOINT", action="append", default=[], help=connect_help)


def add_security_args(p: argparse.ArgumentParser, robot: bool = False) -> None:
    """``--keys`` and ``--insecure``; for a process that signs (``robot``: the
    coordinator and the agents) also ``--unsigned`` and, for the agents,
    ``--keys-stdin``."""
    from common.security.policy import HUBS

    g = p.add_argument_group("security")
    g.add_argument(
        "--keys",
        metavar="DIR",
        type=Path,
        help="a keys folder made by 'rendezvous keys': mutual TLS with this process's "
        "certificate, and every message signed with the pair's secret",
    )
    g.add_argument(
        "--insecure",
        action="store_true",
        help="allow plain tcp beyond loopback (and no TLS even with --keys, whose secret "
        "still signs every message)",
    )
    g.add_argument(
        "--hub",
        default="router",
        choices=HUBS,
        help="whose certificate the TLS endpoint of --connect must present: the router "
        "(default), or the pair's coordinator or agent where that one listens; any other "
        "identity of the CA is refused",
    )
    if robot:
        g.add_argument(
            "--unsigned",
            action="store_true",
            help="UNSAFE: run with no pair secret: messages unsigned, anyone on the bus "
            "can drive the robots; refused beyond loopback",
        )


def security_from_args(args, role: str):
    """The :class:`~common.security.policy.Security` of this command line, checked."""
    from common.core.keys import validate_pair
    from common.security.policy import Security

    validate_pair(args.pair)
    material = None
    if getattr(args, "keys_stdin", False):
        material = _material_from_stdin(role)
    unsigned, hub = getattr(args, "unsigned", False), getattr(args, "hub", "router")
    return Security(role, args.pair, args.keys, args.insecure, material, unsigned, hub).check()


def _material_from_stdin(role: str) -> dict:
    """The key material ``rendezvous run`` hands a spawned agent on its stdin (msgpack),
    read to the end; never on a disk, never in the process's arguments or environment."""
    import sys

    import msgpack

    from common.core.errors import ConfigError

    try:
        m = msgpack.unpackb(sys.stdin.buffer.read(), raw=False)
        parts = ("ca", "cert", "key", "secret")
        if not isinstance(m, dict) or not all(isinstance(m.get(k), bytes) for k in parts):
            raise ValueError
    except (ValueError, TypeError, OSError, msgpack.UnpackException):
        raise ConfigError(f"--keys-stdin: no key material for the {role} on stdin") from None
    return m
