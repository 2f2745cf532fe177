"""What the commands share: the scheme and network options, the output folder, the
one table printer, progress, and the errors that end a command."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from pathlib import Path

from common.base import names as base_models
from common.config.cliargs import add_scenario_args, scenario_from_args
from common.control.estimators import names as estimators
from common.control.laws import names as arm_law_names
from common.core.errors import ConfigError, RendezvousError, clip
from common.core.registry import (
    NETWORK_MODES,
    SCHEMES,
    VARIANTS,
)
from common.net.faults import fault_parameters
from common.perception.sensing import names as sensing_modes
from common.planning.methods import names as planners
from common.sim.plants import names as plants
from coordinator.cli.report import fmt_vec, ms, print_table

__all__ = [
    "PlanFailedError",
    "Progress",
    "add_out_args",
    "add_simulate_args",
    "fmt_vec",
    "ms",
    "network_overrides",
    "output_dir",
    "print_table",
    "scenario_of",
    "write_outputs",
]


class PlanFailedError(RendezvousError):
    """The result was printed but did not meet its constraints (exit code 1)."""


class Progress:
    """A progress bar on stdout for a long run: only on a terminal, not with --json, and
    only once the run has taken more than ``after`` seconds (default 2, or
    ``RENDEZVOUS_PROGRESS_AFTER``: 0 shows it from the first tick)."""

    def __init__(self, label: str, quiet: bool, after: float | None = None):
        if after is None:
            try:
                after = float(os.environ.get("RENDEZVOUS_PROGRESS_AFTER", "2"))
            except ValueError:
                after = 2.0
        self.label, self.after = label, after
        self.on = not quiet and sys.stdout.isatty()
        self.t0 = time.perf_counter()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        if not self.on or (not self.shown and time.perf_counter() - self.t0 < self.after):
            return
        self.shown = True
        width = 30
        filled = int(width * done / max(total, 1))
        sys.stdout.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
        if done >= total:
            sys.stdout.write("\n")
        sys.stdout.flush()

    def close(self) -> None:
        if self.shown:
            sys.stdout.write("\r\033[K")
            sys.stdout.flush()


def scenario_of(args):
    """The scenario of a scheme command (default thesis-<scheme>), with the network
    flags as overrides (so spawned agents get them too)."""
    if args.scheme == "offline" and args.variant != "thesis":
        raise ConfigError(f"--variant {args.variant}: for the online scheme")
    if args.scenario is None and args.config is None:
        args.scenario = f"thesis-{args.scheme}"
    network_overrides(args)
    return scenario_from_args(args)


COMPARISON = "comparison.txt"  # the demo's table of its runs


def run_files() -> set[str]:
    """What a command writes into its folder, as the writers name it — the run's data
    (``common.io.output.FILES``), a sweep's tables, the scene animation, the demo's
    comparison — and so what ``--force`` clears (with every ``.png`` and ``.tmp``)."""
    from common.io.output import FILES
    from coordinator.figures.scene_images import GIF
    from coordinator.sweep.grid import FILES as SWEEP

    return {*FILES.values(), *SWEEP.values(), GIF, COMPARISON}


def runs_root() -> Path:
    """Where a command without ``--out`` makes its run folder: ``runs/`` in the current
    folder, or ``$RENDEZVOUS_RUNS`` (the test suite points it at its own temporary one)."""
    return Path(os.environ.get("RENDEZVOUS_RUNS") or "runs")


CREATED: list[Path] = []  # the output folders this command made (removed if left empty)


def remove_empty_outputs() -> None:
    """A command refused or failed before writing anything: the folders it made for its
    outputs are removed again when they are still empty (no litter of empty run folders)."""
    while CREATED:
        folder = CREATED.pop()
        with contextlib.suppress(OSError):
            folder.rmdir()  # only an empty one


def output_dir(out, label: str, force: bool = False, fresh: bool = True) -> Path:
    """The output folder, checked before anything runs: ``--out`` must be (or become) a
    writable folder; by default a new folder ``runs/<time>-<label>``. With ``fresh`` (a
    run's own folder) a folder that holds files already is refused — an earlier run's
    figures would stand beside the new summary — unless ``force``, which removes the
    files a run writes (named on stderr) and keeps everything else."""
    from common.io.output import new_run_dir

    if out is None:
        root = runs_root()
        try:
            made = new_run_dir(root, label)
        except OSError as exc:
            raise ConfigError(f"cannot create a run folder under {root}/: {exc.strerror}") from None
        CREATED.append(made)
        return made
    if not str(out).strip():
        raise ConfigError("--out: an empty path (give a folder; '.' is the current one)")
    out = Path(out)
    try:
        exists, is_dir = out.exists(), out.is_dir()
        holds = fresh and is_dir and any(out.iterdir())
    except OSError as exc:  # a name too long, a folder we may not look into
        raise ConfigError(f"--out {clip(str(out))}: {exc.strerror}") from None
    if exists and not is_dir:
        raise ConfigError(f"--out {out}: exists and is not a folder")
    if holds:
        if not force:
            raise ConfigError(
                f"--out {out}: the folder holds files already (an earlier run's?); give a new "
                "folder, or --force to replace the files a run writes"
            )
        _clear_run_files(out)
    try:
        if not exists:
            CREATED.append(out)
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"--out {clip(str(out))}: cannot create the folder ({exc.strerror})"
        ) from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: the folder is not writable")
    return out


def _clear_run_files(out: Path) -> None:
    gone, ours = [], run_files()
    for p in sorted(out.iterdir()):
        if p.is_file() and (p.name in ours or p.suffix == ".png" or p.name.endswith(".tmp")):
            try:
                p.unlink()
            except OSError as exc:
                raise ConfigError(f"--force: cannot remove {p} ({exc.strerror})") from None
            gone.append(p.name)
    if gone:
        print(f"rendezvous: --force: removed {len(gone)} files of an earlier run from {out}: "
              f"{', '.join(gone)}", file=sys.stderr)  # fmt: skip


def add_out_args(p: argparse.ArgumentParser, what: str = "output folder") -> None:
    """``--out DIR`` and ``--force``, the same for every command that writes a folder."""
    p.add_argument("--out", help=f"{what} (default: a new folder under runs/); refused when "
                   "it holds files already, unless --force")  # fmt: skip
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an --out folder that holds files already: the files a run writes "
        "(its trajectory, summary, recording and figures) are removed first and named; "
        "anything else stays",
    )


def write_outputs(out: Path, sc, res, plots: bool, mcap: bool = True) -> dict:
    """Trajectory, scenario, summary, ``run.mcap`` (unless ``mcap`` is false) and (unless
    ``plots`` is false) the figures of one run; returns the summary as written."""
    from common.io.output import write_run, write_summary

    history = res.plan.history if res.plan is not None else None
    # what the run measured first: a figure that fails cannot lose it
    d = write_run(out, res.trajectory, res.summary, sc, history, mcap=mcap, arm=res.arm)
    if not plots:
        return d
    from coordinator.figures.plots import figures_of_run

    try:
        res.summary.plots = figures_of_run(out, sc, res.trajectory, res.summary, history)
    except Exception as exc:  # a plotting or rendering library's failure, whatever its type
        raise RendezvousError(
            f"the figures could not be drawn ({type(exc).__name__}: {exc}); the run's data "
            f"are complete in {out} ('rendezvous plot {out}' draws them again)"
        ) from None
    return write_summary(out, res.summary)


def add_simulate_args(p: argparse.ArgumentParser) -> None:
    """The options of 'simulate', shared by 'run'."""
    p.add_argument(
        "scheme",
        choices=SCHEMES,
        help="offline: plan then drive; online: no meeting point in advance",
    )
    add_scenario_args(p, "thesis-offline for offline, thesis-online for online")
    p.add_argument(
        "--arm-law",
        choices=arm_law_names(),
        help="offline arm law (default: the scenario's arm_control.law)",
    )
    p.add_argument(
        "--base",
        choices=base_models(),
        help="base model (default: base.model); car: offline only (two-phase parking)",
    )
    p.add_argument(
        "--planner",
        choices=planners(),
        help="offline planner for laws task-space and z-nullspace (default: planner.method)",
    )
    p.add_argument(
        "--variant",
        choices=VARIANTS,
        default="thesis",
        help="online variant: thesis (Appendix A.3, faithful) or improved (agree on the "
        "meeting point at the phase switch; see docs/reproduction.md)",
    )
    p.add_argument(
        "--plant",
        choices=plants(),
        help="kinematic: the thesis's integration (default); mujoco: physics — masses, velocity "
        "servos within the iiwa's torque limits, wheels on a floor; ros2: the agents drive ROS 2 "
        "robots over their topics ('run' only, wall clock; the scenario's [ros2]) (sim.plant)",
    )
    add_out_args(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    _add_network_args(p)


def _add_network_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group(
        "network between the robots (each flag sets a scenario key: network.* / faults.*)"
    )
    g.add_argument(
        "--mode",
        choices=NETWORK_MODES,
        help="centralized: the coordinator closes both loops; decentralized: each robot runs "
        "its own law from what it hears of the other (network.mode)",
    )
    g.add_argument(
        "--estimator",
        choices=estimators(),
        help="none: hold the last message; kf: Kalman prediction to now (network.estimator)",
    )
    g.add_argument(
        "--sensing",
        choices=sensing_modes(),
        help="decentralized online: how the base learns of the end effector — network (the "
        "arm's messages) or camera (its cameras and the marker cube, nothing from the arm; "
        "camera.*) (network.sensing)",
    )
    for flag, _, _, text in _SCALED:  # a flag per fault parameter that declares one
        g.add_argument(f"--{flag}", type=float, help=text)
    g.add_argument("--seed", type=int, help="seed of the fault streams (network.seed)")
    g.add_argument(
        "--link",
        action="append",
        default=[],
        metavar="LINK:KEY=VALUE",
        help="per-link override, e.g. --link arm_cmd:drop=0.5 --link ee_state:delay=0.3 "
        "(links: arm_state, base_state, arm_cmd, base_cmd, ee_state, base_phase; delays in s)",
    )


# (flag, scenario key, scale to the key's unit, help) of each fault parameter with a flag
_SCALED = tuple(
    (flag[0], f"faults.{name}", flag[1], flag[2])
    for name, _, _, _, flag in fault_parameters()
    if flag is not None
)


def network_overrides(args) -> None:
    """Turn the network flags into scenario overrides."""
    ov = []
    if getattr(args, "plant", None):
        ov.append(f'sim.plant="{args.plant}"')
    if getattr(args, "mode", None):
        ov.append(f'network.mode="{args.mode}"')
    if getattr(args, "estimator", None):
        ov.append(f'network.estimator="{args.estimator}"')
    if getattr(args, "sensing", None):
        ov.append(f'network.sensing="{args.sensing}"')
    for flag, key, scale, _ in _SCALED:
        v = getattr(args, flag.replace("-", "_"), None)
        if v is not None:
            if not math.isfinite(v):
                raise ConfigError(f"--{flag} must be finite")
            ov.append(f"{key}={v * scale!r}")
    if getattr(args, "seed", None) is not None:
        ov.append(f"network.seed={args.seed}")
    if getattr(args, "link", None):
        ov.append("faults.links=" + json.dumps(list(args.link)))
    args.overrides = [*args.overrides, *ov]
