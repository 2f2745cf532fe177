"""``rendezvous replay RUN_DIR``: a saved run in 3D in the browser."""

from __future__ import annotations

from pathlib import Path

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a saved run in 3D in the browser",
        description="Serve an interactive 3D replay of a run folder on a local web page "
        "(viser): both robots of the MuJoCo scene — the arm drawn from the project's URDF — "
        "the floor, the meeting point, the end effector's (orange) and the base's (blue) "
        "paths, and a timeline to scrub, with 'play' and a speed. Open the printed address "
        "in a browser; Ctrl-C stops. Nothing is written.",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the run folder")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to serve on (default 127.0.0.1: this machine only)",
    )
    p.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    p.add_argument(
        "--at", type=float, default=0.0, metavar="SECONDS", help="run time shown first (default 0)"
    )
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from common.assembly.saved import load_run
    from common.core.errors import ConfigError
    from coordinator.views.replay import serve

    if not 0 < args.port < 65536:
        raise ConfigError(f"--port {args.port}: not a TCP port")
    saved = load_run(args.run_dir)
    t_end = float(saved.trajectory.t[-1])
    if not 0.0 <= args.at <= t_end:  # nan too
        raise ConfigError(f"--at {args.at:g}: the run lasts 0 to {t_end:g} s")
    can_serve(args.host, args.port)
    from coordinator.views.gate import warn_if_exposed

    warn_if_exposed(args.host, lambda line: print(f"rendezvous: {line}", file=sys.stderr))

    def ready(url: str) -> None:
        print(f"replay of {saved.label}: open {url}  (Ctrl-C stops)", flush=True)

    try:
        serve(saved, args.host, args.port, ready=ready, at=args.at)
    except OSError as exc:
        print(
            f"rendezvous: error: cannot serve on {args.host}:{args.port}: {exc.strerror}",
            file=sys.stderr,
        )
        return 1
    except KeyboardInterrupt:
        print("replay stopped", file=sys.stderr)
    return 0


def can_serve(host: str, port: int) -> None:
    """Fail at once, with one line, where the web server could not listen: a host name
    that does not resolve, an address that is not this machine's, a port in use (the web
    server itself would wait on them without a word)."""
    import socket

    from common.core.errors import ConfigError, RendezvousError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ConfigError(f"--host {host}: cannot resolve it ({exc})") from None
    family, kind, proto, _, addr = infos[0]
    with socket.socket(family, kind, proto) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as exc:
            raise RendezvousError(f"cannot serve on {host}:{port}: {exc.strerror}") from None
