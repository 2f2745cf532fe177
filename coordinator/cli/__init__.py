"""The ``rendezvous`` command line: one module per command, each with ``register``
(its parser) and the function that runs it.

Every user error (bad scenario, unknown key, unreachable target, a planner that did
not converge) ends with one ``rendezvous: error: ...`` line on stderr and a non-zero
exit code: 2 for invalid input, 1 for a request that cannot be met.
"""

from __future__ import annotations

import argparse
import sys
from importlib import metadata

from common.core.errors import ConfigError, RendezvousError
from coordinator.cli import (
    agent,
    bench,
    collect,
    compare,
    demo,
    export,
    fleet,
    keys,
    plan,
    plot,
    replay,
    ros2,
    run,
    scenarios,
    simulate,
    sweep,
    view,
)
from coordinator.cli._common import remove_empty_outputs

__all__ = ["build_parser", "main"]

EXIT_FAILED = 1
EXIT_USAGE = 2
COMMANDS = (
    plan,
    simulate,
    run,
    agent,
    collect,
    keys,
    sweep,
    fleet,
    demo,
    bench,
    plot,
    compare,
    replay,
    export,
    view,
    ros2,
    scenarios,
)


def _version() -> str:
    try:
        return metadata.version("rendezvous")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rendezvous",
        description="A fixed-base arm and a wheeled mobile robot meet to hand an object over: "
        "meeting-point planners, controllers and distributed agents (a reproduction "
        "and extension of a diploma thesis on arm–base consensus).",
        epilog="Run 'rendezvous COMMAND --help' for each command's options.",
    )
    parser.add_argument("--version", action="version", version=f"rendezvous {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


def error_line(exc: Exception) -> str:
    """An error as its one line: the first line of its message, a quoted value within it
    clipped (:func:`~common.core.errors.clip`) so that the line stays readable."""
    from common.core.errors import clip

    return clip(" ".join(str(exc).split()), 600)


def main(argv=None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "agent" and len(argv) >= 2 and argv[1] in ("arm", "base"):
        # everything after the role belongs to the agent's own parser
        return agent.run_agent(parser.parse_args(argv[:2]), argv[2:])
    args = parser.parse_args(argv)
    from numpy.linalg import LinAlgError

    try:
        code = args.func(args)
        if code:
            remove_empty_outputs()
        return code
    except ConfigError as exc:
        remove_empty_outputs()
        print(f"rendezvous: error: {error_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except RendezvousError as exc:
        remove_empty_outputs()
        print(f"rendezvous: error: {error_line(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except (ArithmeticError, LinAlgError) as exc:
        # the net under the scenario's bounds: numbers within them that a scheme still
        # cannot compute with (a gain so large the integration overflows) end in one line
        print(f"rendezvous: error: the computation failed ({type(exc).__name__}: {exc}); "
              "the scenario's numbers are beyond what the scheme can compute with",
              file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    except MemoryError:
        print("rendezvous: error: out of memory (a shorter sim.duration or a larger sim.dt "
              "records less)", file=sys.stderr)  # fmt: skip
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("rendezvous: interrupted", file=sys.stderr)
        return 130
    except SystemError as exc:  # Ctrl-C within a compiled kernel's call back into Python
        from coordinator.run.driver import signal_cause

        if signal_cause(exc, KeyboardInterrupt) is None:
            raise
        print("rendezvous: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into head: not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
