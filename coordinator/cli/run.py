"""``rendezvous run``: a scheme with the robots as agent processes over Zenoh."""

from __future__ import annotations

import json
import sys
from dataclasses import replace

from common.config.cliargs import add_security_args, add_zenoh_args
from common.core.errors import ConfigError
from common.core.registry import CLOCKS
from coordinator.cli._common import (
    PlanFailedError,
    Progress,
    add_simulate_args,
    ms,
    output_dir,
    print_table,
    scenario_of,
    write_outputs,
)
from coordinator.cli.simulate import result_rows

__all__ = ["register", "run_options"]


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run the offline or online scheme as distributed agents over Zenoh",
        description="Run a scheme with the arm and the base as separate agent processes that "
        "publish their state over Zenoh and a centralized coordinator (this process) that "
        "computes both commands every tick. By default it spawns the two agents, waits for "
        "their liveliness, runs, writes the same outputs as 'simulate' plus transport "
        "statistics, and tears the agents down, also when interrupted or when an agent "
        "fails. With --clock sim (lockstep) the trajectory is bit-for-bit the one of "
        "'rendezvous simulate' with the same options (the compiled ticks by default, the "
        "numpy path with --set sim.compiled=false: each driver runs the same one). "
        "--realtime puts the wall clock's control threads at SCHED_FIFO for 1 kHz loops.",
    )
    add_simulate_args(p)
    _autonomous_choice(p)
    p.add_argument(
        "--clock",
        choices=CLOCKS,
        help="sim: lockstep driven by the coordinator, as fast as possible, deterministic; "
        "wall: every process keeps real time at 1/dt (default sim; wall, the only choice, "
        "with --plant ros2)",
    )
    add_zenoh_args(
        p,
        listen_help="endpoint the coordinator listens on (default: a free tcp/127.0.0.1 port, "
        "which the spawned agents connect to); repeatable",
        connect_help="endpoint the coordinator connects to (e.g. a router); repeatable",
    )
    add_security_args(p, robot=True)
    p.add_argument(
        "--no-spawn",
        action="store_true",
        help="do not spawn the agents: wait for agents started separately",
    )
    p.add_argument(
        "--wait",
        type=float,
        default=30.0,
        help="seconds to wait for the agents' liveliness (default 30)",
    )
    p.add_argument(
        "--tick-timeout",
        type=float,
        default=None,
        help="seconds of silence from an agent after which the run fails (default: 30 in "
        "lockstep, where a tick that plans a route takes seconds on a loaded machine; "
        "5 under the wall clock)",
    )
    p.add_argument(
        "--watchdog",
        type=float,
        default=0.5,
        help="spawned agents' watchdog: real seconds without a valid message from the "
        "coordinator before zero velocity (default 0.5); with faults in the loop, "
        "network.watchdog (in the run's clock) also bounds the age of the command applied",
    )
    p.add_argument(
        "--retransmit", type=float, default=0.05, help="lockstep re-send interval (s, default 0.05)"
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="wall clock: run the coordinator's and the spawned agents' control threads at "
        "SCHED_FIFO priority where the OS allows (root or CAP_SYS_NICE; said otherwise) and "
        "freeze the set-up's objects out of the garbage collector — for 1 kHz loops",
    )
    p.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="say on stderr when both agents have joined and the run starts",
    )
    _add_live_args(p)
    p.set_defaults(func=run)


def _autonomous_choice(p) -> None:
    """``--mode autonomous``: the decentralized scheme with no coordinator at all."""
    from common.core.registry import NETWORK_MODES

    (mode,) = [a for a in p._actions if a.dest == "mode"]
    mode.choices = (*NETWORK_MODES, "autonomous")
    mode.help += (
        "; autonomous: the decentralized scheme with no coordinator — the two agents agree "
        "on the session between them and each records itself; this command only launches "
        "them and collects their records into --out (the records in --out/agents)"
    )


def _add_live_args(p) -> None:
    """Where the run is shown live: Foxglove's WebSocket, ROS 2."""
    p.add_argument(
        "--live",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="serve the run live over Foxglove's WebSocket protocol on 127.0.0.1:PORT "
        "(default 8765; open it in Foxglove: Open connection → Foxglove WebSocket) — the "
        "channels of run.mcap as each tick is recorded; meant for --clock wall",
    )
    p.add_argument(
        "--ros2",
        nargs="?",
        const="rendezvous",
        metavar="NAMESPACE",
        help="publish the run live on ROS 2 under NAMESPACE (default rendezvous): joint "
        "states, robot_description, odometry, /tf, the commands and the meeting point, for "
        "rviz2, Foxglove or ros2 bag record (docs/ros2.md; needs the ros2 extra)",
    )


def _scenario_argv(args) -> list[str]:
    """The scenario arguments of this command line, for the spawned agents."""
    from common.config.cliargs import scenario_argv

    config = args.config.resolve() if args.config else None
    return scenario_argv(args.scenario, config, args.overrides)


def _scheme_argv(args) -> list[str]:
    """What a decentralized agent must know of the scheme to run its half."""
    out = ["--scheme", args.scheme, "--variant", args.variant]
    if args.arm_law:
        out += ["--arm-law", args.arm_law]
    if args.planner:
        out += ["--planner", args.planner]
    return out


def run_options(args, progress=None, sc=None):
    """The :class:`~coordinator.run.driver.RunOptions` of this command line, validated
    (``sc``: the scenario, for the clock its plant allows)."""
    from common.core.keys import validate_pair
    from common.sim.robots import clock_for
    from coordinator.run.driver import RunOptions

    clock = clock_for(sc, args.clock) if sc is not None else (args.clock or "sim")

    validate_pair(args.pair)
    if args.keys is not None or args.unsigned or args.no_spawn or args.zenoh_config:
        from common.security.policy import Security  # the spawned default makes its own

        Security("coordinator", args.pair, args.keys, args.insecure,
                 unsigned=args.unsigned, hub=args.hub).check()  # fmt: skip
    for name in ("wait", "tick_timeout", "watchdog", "retransmit"):
        if getattr(args, name) is not None and not getattr(args, name) > 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be > 0")
    return RunOptions(
        clock=clock,
        pair=args.pair,
        zenoh_config=args.zenoh_config,
        spawn=not args.no_spawn,
        hub=args.hub,
        listen=args.listen,
        connect=args.connect,
        wait=args.wait,
        tick_timeout=args.tick_timeout,
        retransmit=args.retransmit,
        watchdog=args.watchdog,
        agent_args=[*_scenario_argv(args), *_scheme_argv(args)],
        progress=progress,
        keys=args.keys,
        insecure=args.insecure,
        unsigned=args.unsigned,
        verbose=args.verbose,
        realtime=args.realtime,
    )


def run(args) -> int:
    from common.assembly.setup import setup
    from common.sim.simulate import SimResult
    from coordinator.run.driver import RunInterruptedError, run_session

    autonomous = args.mode == "autonomous"
    if autonomous:
        args.mode = "decentralized"
    sc = scenario_of(args)
    if autonomous:
        return _run_autonomous(args, sc)
    progress = Progress("running", quiet=args.json)
    opts = run_options(args, progress, sc)
    if args.live is not None and not 0 <= args.live < 65536:
        raise ConfigError(f"--live {args.live}: not a TCP port")
    st = setup(sc, args.scheme, args.arm_law, args.base, args.planner, args.variant)
    from common.sim.plants import plant

    plant(sc.sim.plant).check(sc, st.arm)  # a bad [ros2] in one line here, not from both agents
    out = output_dir(args.out, f"run-{args.scheme}", args.force)
    sinks = [s for s in (_live(args, sc, st), _ros2(args, sc, st)) if s is not None]
    if sinks:
        opts = replace(opts, listener=_fan_out(sinks))
    try:
        st, T, summary = run_session(st, opts)  # st: re-planned if it took over
    except RunInterruptedError as exc:
        print(f"rendezvous: {exc}", file=sys.stderr)
        return 128 + exc.signum
    finally:
        for sink in sinks:
            sink.close()
    progress.close()
    written = write_outputs(out, st.sc, SimResult(args.scheme, T, summary, st.plan, st.arm),
                            not args.no_plots)  # fmt: skip
    if args.json:
        print(json.dumps(written))
    else:
        _print_run(summary, out)
    failure = summary.failure
    if failure is not None and "signal" in failure:  # the partial run is written
        print(f"rendezvous: {failure['reason']}; partial run in {out}", file=sys.stderr)
        return 128 + failure["signal"]
    if failure is not None:
        raise PlanFailedError(f"run failed: {failure['reason']} (outputs in {out})")
    return 0


def _run_autonomous(args, sc) -> int:
    """Launch the pair, wait for it, collect its records (the launcher is not in the
    loop: the agents finish, and record, without it)."""
    from common.assembly.setup import setup
    from coordinator.cli.collect import write_collected
    from coordinator.run.autonomous import launch

    if args.live is not None or args.ros2 is not None or args.listen or args.no_spawn:
        raise ConfigError("--mode autonomous: no coordinator runs, so no --live, --ros2, "
                          "--listen or --no-spawn (start the agents by hand with 'rendezvous "
                          "agent ROLE --autonomous' for those set-ups)")  # fmt: skip
    opts = run_options(args, None, sc)
    setup(sc, args.scheme, args.arm_law, args.base, args.planner, args.variant)  # fails here
    if args.base:  # both agents say the base's model in the handshake
        opts = replace(opts, agent_args=[*opts.agent_args, "--set", f'base.model="{args.base}"'])
    out = output_dir(args.out, f"run-{args.scheme}", args.force)
    records = out / "agents"
    if not args.json:
        print(f"rendezvous: launching the autonomous pair {opts.pair}; records in {records}",
              file=sys.stderr, flush=True)  # fmt: skip
    launched = launch(opts, records)
    summary, written = write_collected(records / "arm", records / "base", out,
                                       plots=not args.no_plots)  # fmt: skip
    if args.json:
        print(json.dumps(written))
    else:
        rows = result_rows(summary)
        rows += [("agents", f"exit codes {launched.exit_codes}, {launched.elapsed_s:.2f} s"),
                 ("outputs", str(out))]  # fmt: skip
        print_table(rows)
    if summary.failure is not None:
        raise PlanFailedError(f"run failed: {summary.failure['reason']} (outputs in {out})")
    return 0


def _live(args, sc, st):
    """The live server of --live, started before the agents (its address on stderr)."""
    if args.live is None:
        return None
    from common.core.errors import RendezvousError
    from coordinator.views.live import LiveServer

    try:
        live = LiveServer(sc, st.arm, args.live)
    except OSError as exc:
        raise RendezvousError(exc.strerror) from None
    print(f"rendezvous: live on {live.url} (Foxglove: Open connection → Foxglove WebSocket)",
          file=sys.stderr, flush=True)  # fmt: skip
    return live


def _ros2(args, sc, st):
    """The live ROS 2 bridge of --ros2 (its namespace on stderr)."""
    if args.ros2 is None:
        return None
    from common.ros2 import require_rclpy
    from common.ros2.bridge import Ros2Bridge

    require_rclpy()
    bridge = Ros2Bridge(sc, st.arm, args.ros2)
    tf = "" if bridge.has_tf else "; no /tf (tf2_msgs not installed: see docs/ros2.md)"
    print(f"rendezvous: live on ROS 2 under {bridge.prefix} (ROS_DOMAIN_ID "
          f"{bridge.domain}; rviz2: fixed frame {bridge.world}{tf})", file=sys.stderr,
          flush=True)  # fmt: skip
    return bridge


def _fan_out(sinks):
    """One recorder listener that hands each row to every live sink."""
    if len(sinks) == 1:
        return sinks[0].listener

    def listener(T, i: int) -> None:
        for sink in sinks:
            sink.listener(T, i)

    return listener


def _print_run(s, out) -> None:
    dist, tr = s.distributed, s.transport["coordinator"]
    rows = result_rows(s)
    rows[2:2] = [
        ("clock / pair", f"{dist['clock']} / {dist['pair']}"),
        (
            "ticks",
            f"{s.steps} ({dist['ticks_per_s']:.0f} ticks/s; start-up {dist['startup_s']:.2f} s)",
        ),
    ]
    rows += [
        (
            "messages",
            f"sent {tr['sent']}, received {tr['received']}, rejected {tr['rejected']}, "
            f"retransmits {tr['retransmits']}",
        ),
        ("round trip arm", ms(tr["round_trip_s"]["arm"])),
        ("round trip base", ms(tr["round_trip_s"]["base"])),
    ]
    if "tick_jitter_s" in tr:
        rows.append(("tick jitter", ms(tr["tick_jitter_s"]) + f", missed {tr['missed_deadlines']}"))
    if s.failure is not None:
        rows.append(("FAILURE", s.failure["reason"]))
    rows += [("wall time", f"{s.elapsed_s:.3f} s"), ("outputs", str(out))]
    print_table(rows)
