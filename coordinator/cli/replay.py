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

    from common.errors import ConfigError
    from common.output import load_run
    from coordinator.replay import serve

    if not 0 < args.port < 65536:
        raise ConfigError(f"--port {args.port}: not a TCP port")
    saved = load_run(args.run_dir)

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
