"""``rendezvous bench``: performance as ratios against a baseline in the same process."""

from __future__ import annotations

from common.config.cliargs import add_scenario_args

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="performance benchmarks (ratios against a baseline in the same process)",
        description="Performance benchmarks. Each prints absolute times and the ratio "
        "against a baseline measured in the same process.",
    )
    bsub = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    b = bsub.add_parser(
        "plan",
        help="thesis-offline redundancy planning: finite-difference vs exact gradient",
        description="Run the thesis-offline redundancy planning (1800 steps) with the "
        "thesis's finite-difference gradient (baseline) and with the exact gradient, "
        "best of --repeat runs each, and print both times, their ratio and the cost "
        "per iteration.",
    )
    add_scenario_args(b, "thesis-offline")
    b.add_argument("--repeat", type=int, default=5, help="runs of each variant (default 5)")
    b = bsub.add_parser(
        "simulate",
        help="the 18 s offline and 30 s online scenarios: steps/s and real-time factor",
        description="Simulate thesis-offline (18 s) and thesis-online (30 s) in one process, "
        "best of --repeat runs, and print wall time, steps per second, the real-time factor "
        "(simulated / wall time) and the cost of one step as a ratio to one FK + Jacobian "
        "evaluation measured in the same process.",
    )
    b.add_argument("--repeat", type=int, default=3, help="runs of each scenario (default 3)")
    _add_run(bsub)
    _add_qp(bsub)
    bsub.add_parser(
        "plants",
        help="the thesis's schemes on the kinematic and the MuJoCo physics plant, side by side",
        description="Simulate the offline scheme (laws 1-4) and the online scheme (both "
        "variants) on the kinematic plant (the baseline) and on the MuJoCo physics plant, "
        "and print a Markdown table: final errors, rendezvous distance and heading, time to "
        "rendezvous, peak joint torque against the iiwa's limits, wheel slip, real-time "
        "factor.",
    )
    b = bsub.add_parser(
        "pairs",
        help="how many pairs run at 100 Hz through one router, CPU per process",
        description="Start one secured router and N pairs (a coordinator and two agents "
        "each, every process a client of the router) running the online scheme under the "
        "wall clock at 100 Hz, for each N of --pairs; print missed deadlines, tick jitter "
        "and the CPU of each kind of process (from /proc, over --window seconds of steady "
        "running), the per-pair cost against N = 1 as the baseline; then a bare "
        "three-process zenoh lockstep at 100 Hz over the same keys and TLS, and a pair's CPU "
        "as a multiple of it. Linux only.",
    )
    b.add_argument("--pairs", default="1,2,4,8", help="pair counts (default 1,2,4,8)")
    b.add_argument(
        "--window", type=float, default=5.0, help="seconds of steady running measured (default 5)"
    )
    b = bsub.add_parser(
        "sweep",
        help="the default 96-run sweep: compiled arm tick against the numpy path",
        description="Run the default 96-run sweep on --workers local processes on the numpy "
        "path (the baseline) and with the compiled arm tick (what 'rendezvous sweep' runs), "
        "one after the other in this process, and print both wall times, the mean cost of a "
        "run and the ratio.",
    )
    b.add_argument("--workers", type=int, default=2, help="local processes (default 2)")
    cam = bsub.add_parser(
        "camera",
        help="the cost of a camera frame: render, the camera's flaws, detect, pose",
        description="Render each of the base's cameras (sensing = camera) at 60 states of the "
        "thesis-online run and time, in the same run, the render (the baseline), the "
        "camera's flaws (distortion, blur, noise), the marker detection and the pose, per "
        "camera, and what a 30 s camera run spends. With --wall, also one 30 s wall-clock "
        "camera run over agent processes: the ticks each agent missed or dropped, the arm "
        "agent (which films nothing) as the baseline of the base's.",
    )
    cam.add_argument(
        "--wall",
        action="store_true",
        help="also the wall-clock camera run over agents (30 s, --realtime where allowed)",
    )
    for b in bsub.choices.values():
        b.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        b.set_defaults(func=run)


def run(args) -> int:
    from coordinator.bench import measure as bench

    return bench.run(args)


def _add_run(bsub) -> None:
    """``bench run``'s parser."""
    b = bsub.add_parser(
        "run",
        help="the three-process loop: lockstep ticks/s, round trips, wall-clock jitter",
        description="Run thesis-online as three processes in lockstep (ticks/s, command→state "
        "round-trip percentiles, equality with simulate), with the in-process simulate rate "
        "measured beside it as the baseline and the bare transport's ceilings, then a short "
        "wall-clock run (at 1/dt, or --wall-hz) for the tick jitter and missed deadlines of "
        "every process.",
    )
    b.add_argument(
        "--seconds",
        type=float,
        help="length of the lockstep run (default: the scenario's 30 s, 3000 ticks); the bare "
        "ceilings beside it run as many ticks",
    )
    b.add_argument(
        "--wall-seconds", type=float, default=3.0, help="length of the wall-clock run (default 3)"
    )
    b.add_argument(
        "--wall-hz",
        type=float,
        help="rate of the wall-clock run (default 1/sim.dt = 100 Hz; 1000: the KUKA FRI's, "
        "with its targets of <= 0.1 %% missed deadlines and tick jitter p99 <= 0.2 ms)",
    )
    b.add_argument(
        "--realtime",
        action="store_true",
        help="the wall-clock run as 'run --realtime' (SCHED_FIFO control threads)",
    )


def _add_qp(bsub) -> None:
    b = bsub.add_parser(
        "qp",
        help="the cost of an arm tick through the velocity QP (joint_limits = qp)",
        description="Time the thesis-offline arm law's tick alone (the baseline: its compiled "
        "kernel), the same tick through the velocity QP of joint_limits = qp, and through the "
        "QP with its dampers on an obstacle (a lamp in the arm's swing), over the 1800 "
        "postures of the thesis run, best of --repeat; print µs per tick and the ratios.",
    )
    b.add_argument("--repeat", type=int, default=3, help="passes of each case (default 3)")
