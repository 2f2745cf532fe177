"""``rendezvous agent ROLE`` and ``rendezvous router``: the processes of a deployment."""

from __future__ import annotations

import sys

from common.config.cliargs import add_security_args, add_zenoh_args
from common.core.errors import ConfigError
from common.core.keys import ROLES

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "agent",
        help="run one robot's agent process (arm or base); see 'rendezvous agent arm --help'",
        description="Run the arm or the base agent (the same as 'python -m agents.arm' / "
        "'python -m agents.base'). Every further option is the agent's: see "
        "'rendezvous agent arm --help'.",
    )
    p.add_argument("role", choices=ROLES, help="which robot")
    p.set_defaults(func=run_agent)

    p = sub.add_parser(
        "router",
        help="run a Zenoh router (for deployments without zenohd)",
        description="Open a Zenoh session in router mode on --listen endpoints and route "
        "until SIGINT/SIGTERM: agents and coordinators in client mode connect to it. With "
        "--keys one certificate holds at most --sessions-per-identity sessions (a viewer's "
        "cannot fill the router; the pair's identities keep their room).",
    )
    add_zenoh_args(
        p,
        listen_help="endpoint to listen on (repeatable, required)",
        connect_help="endpoint of another router (repeatable)",
    )
    add_security_args(p)
    p.add_argument(
        "--sessions-per-identity",
        type=int,
        default=16,
        metavar="N",
        help="with --keys: sessions one certificate may hold at once (default 16); one "
        "beyond is closed, said once per identity",
    )
    p.set_defaults(func=run_router)


def run_agent(args, rest=()) -> int:
    import importlib

    # run-time dispatch: the coordinator's code does not depend on the agents' code
    return importlib.import_module(f"agents.{args.role}").main(list(rest))


def pairs_of(keys) -> list[str]:
    """The pairs a keys folder holds (a folder with a pair.key); a folder whose name is no
    pair id (a wildcard would open every pair) is left out, with one line saying so."""
    from common.core.keys import validate_pair

    pairs = []
    for p in sorted(keys.iterdir()):
        if not (p / "pair.key").is_file():
            continue
        try:
            pairs.append(validate_pair(p.name))
        except ConfigError:
            print(f"rendezvous router: ignoring {p}: {p.name!r} is not a pair id",
                  file=sys.stderr)  # fmt: skip
    return pairs


ROUTER_CLOSE_S = 10.0  # the longest a router's shutdown may take


def run_router(args) -> int:
    import faulthandler
    import signal
    import threading

    from common.net.transport import ZenohBus, zenoh_config
    from common.security.policy import Security, acl_config

    if not args.listen:
        raise ConfigError("rendezvous router needs at least one --listen ENDPOINT")
    sec = Security("router", args.pair, args.keys, args.insecure).check()
    # the pairs whose access control it enforces: every pair folder of the keys that
    # holds its secret, or — a router given only its own identity — the --pair one
    pairs = (pairs_of(args.keys) or [args.pair]) if sec.tls else []
    acl = acl_config(pairs, "router") if sec.tls else None
    if not 1 <= args.sessions_per_identity <= 1000:
        raise ConfigError("--sessions-per-identity must be 1-1000")
    # its --connect peers are routers whose identities its access control already judges
    conf = zenoh_config(args.listen, args.connect, args.zenoh_config, "router", sec, acl,
                        probe=False)  # fmt: skip
    bus = ZenohBus(conf)
    if sec.tls:  # one certificate holds at most so many sessions (common.security.door)
        from common.security.door import SessionCap

        SessionCap(args.sessions_per_identity, _say).watch(bus.session)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    guard = f"mutual TLS, access control for pairs {', '.join(pairs)}" if sec.tls else "plain"
    print(f"rendezvous router listening on {', '.join(args.listen)} ({guard})", file=sys.stderr,
          flush=True)  # fmt: skip
    try:
        # a signal may land on one of zenoh's threads, which does not wake a main thread
        # blocked for ever on the event: it looks again every moment
        while not stop.wait(0.2):
            pass
    finally:
        # a close that hangs (a link mid-handshake under load) must not keep the router
        # alive: after ROUTER_CLOSE_S every thread's stack goes to stderr and it exits
        faulthandler.dump_traceback_later(ROUTER_CLOSE_S, exit=True)
        bus.close()
        faulthandler.cancel_dump_traceback_later()
    return 0


def _say(line: str) -> None:
    print(f"rendezvous router: {line}", file=sys.stderr, flush=True)
