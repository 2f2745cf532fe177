"""``rendezvous view --pair ID``: watch a pair's run live in Foxglove."""

from __future__ import annotations

import sys
import time

from common.config.cliargs import add_scenario_args, add_security_args, add_zenoh_args

__all__ = ["add_watch_args", "register", "watch_pair"]


def register(sub) -> None:
    p = sub.add_parser(
        "view",
        help="watch a pair's robots live in Foxglove, from the network",
        description="Join a pair's Zenoh keys as a plain subscriber — a run started anywhere "
        "on the network, secured or not — and serve what the robots publish live over "
        "Foxglove's WebSocket protocol (the channels of run.mcap; open ws://HOST:PORT in "
        "Foxglove: Open connection → Foxglove WebSocket). It never publishes on the robots' "
        "keys. With --keys it connects with the keys folder's 'viewer' identity (mutual TLS; "
        "the hub lets that identity only subscribe) and, where the folder holds the pair's "
        "pair.key, drops messages that are not authentic. The scenario tells the arm's "
        "mount and the base's geometry (default thesis-online). Ctrl-C stops.",
    )
    add_watch_args(p)
    p.add_argument(
        "--host", default="127.0.0.1", help="address the WebSocket serves on (default 127.0.0.1)"
    )
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765)")
    p.add_argument(
        "--backlog",
        type=int,
        default=1024,
        metavar="MESSAGES",
        help="messages buffered for each Foxglove client; one that falls further behind loses "
        "the oldest, so the view stays live (default 1024: a tick is eight or nine; a fast "
        "lockstep run publishes ≈ 1000 ticks a second)",
    )
    p.set_defaults(func=run)


def add_watch_args(p) -> None:
    """The options of a read-only viewer of a pair: its hub, keys, scenario, --wait, --for."""
    add_zenoh_args(
        p,
        listen_help="endpoint to listen on (rarely needed); repeatable",
        connect_help="endpoint of the pair's hub: the run's --listen endpoint or a router "
        "(e.g. tls/127.0.0.1:7447); repeatable",
    )
    add_security_args(p)
    add_scenario_args(p, "thesis-online")
    p.add_argument(
        "--wait",
        type=float,
        default=30.0,
        help="seconds to wait for the hub to come up (default 30)",
    )
    p.add_argument(
        "--for",
        dest="seconds",
        type=float,
        metavar="SECONDS",
        help="stop after this many seconds (default: until Ctrl-C)",
    )


def run(args) -> int:
    from common.core.errors import ConfigError, RendezvousError
    from coordinator.views.live import LiveServer

    if not 0 <= args.port < 65536:
        raise ConfigError(f"--port {args.port}: not a TCP port")
    if args.backlog < 1:
        raise ConfigError(f"--backlog {args.backlog}: give at least 1 message")

    from coordinator.views.gate import warn_if_exposed

    warn_if_exposed(args.host, lambda line: print(f"rendezvous: {line}", file=sys.stderr))

    def sink(sc, arm):
        try:
            return LiveServer(
                sc, arm, args.port, args.host, name=f"rendezvous {args.pair}", backlog=args.backlog
            )
        except OSError as exc:
            raise RendezvousError(exc.strerror) from None

    def started(live, check: str) -> str:
        return (
            f"viewing pair {args.pair} on {live.url} ({check}); Foxglove: Open connection → "
            "Foxglove WebSocket"
        )

    return watch_pair(args, sink, started)


def watch_pair(args, make_sink, started) -> int:
    """Hear a pair as the read-only viewer and hand its rows to a live sink (a
    :class:`~coordinator.views.live.LiveServer`, a ROS 2 bridge) until Ctrl-C or ``--for``.

    Args:
        args: the command line (zenoh, security, scenario, ``wait``, ``seconds``).
        make_sink: ``make_sink(sc, arm)`` → the sink (``publish``, ``new_session``, ``close``).
        started: ``started(sink, check)`` → the line said once it is up.
    """
    from common.assembly.factory import arm_from_scenario, objective_from_scenario
    from common.config.cliargs import scenario_from_args, security_from_args
    from common.core.errors import ConfigError, RendezvousError
    from common.net.transport import ZenohBus, open_with_retry, zenoh_config
    from common.security.pki import read_secret
    from coordinator.views.viewer import PairViewer

    if not args.wait > 0:
        raise ConfigError("--wait must be > 0")
    if args.seconds is not None and not args.seconds > 0:
        raise ConfigError("--for must be > 0")
    if not (args.connect or args.listen or args.zenoh_config):
        raise ConfigError("give the pair's hub: --connect ENDPOINT (or --zenoh-config FILE)")
    sec = security_from_args(args, "viewer")
    sc = scenario_from_args(args)
    arm = arm_from_scenario(sc)
    secret = None
    if args.keys is not None and (args.keys / args.pair / "pair.key").is_file():
        secret = read_secret(args.keys / args.pair / "pair.key")

    def conf():
        return zenoh_config(args.listen, args.connect, args.zenoh_config, "client", sec)

    # a bad endpoint or file: one line now, not after the wait (the hub may come later)
    zenoh_config(args.listen, args.connect, args.zenoh_config, "client", sec, probe=False)
    live = make_sink(sc, arm)
    try:
        bus = open_with_retry(ZenohBus, conf, args.wait, "view")
    except RendezvousError:
        live.close()
        raise
    viewer = PairViewer(bus, args.pair, sc, arm, objective_from_scenario(sc), live, secret)
    check = "messages checked with the pair's key" if secret else "messages not authenticated"
    print(started(live, check), file=sys.stderr, flush=True)
    t_end = None if args.seconds is None else time.monotonic() + args.seconds
    try:
        while t_end is None or time.monotonic() < t_end:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()
        live.close()
    dropped = ", ".join(f"{k}: {v}" for k, v in viewer.rejected.items()) or "none"
    print(
        f"heard {viewer.heard} states, published {viewer.published} ticks; dropped: {dropped}; "
        f"re-sent or overtaken: {viewer.overtaken}; unpaired: {viewer.unpaired}; still waiting "
        f"for the other robot: {viewer.waiting}; sessions: {viewer.sessions}",
        file=sys.stderr,
    )
    return 0
