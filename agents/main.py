"""``rendezvous agent ROLE`` (also ``python -m agents.ROLE``): the command line of one
robot's process."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from agents.runtime import Agent, AgentOptions
from common.base import names as base_models
from common.control.laws import names as arm_law_names
from common.core.keys import Keys
from common.core.registry import CLOCKS, SCHEMES, VARIANTS
from common.planning.methods import names as planners
from common.sim.plants import names as plants

__all__ = ["agent_parser", "main"]


def _add_runtime_args(p) -> None:
    """The watchdog, the lockstep re-send, the wall clock's real-time priority."""
    p.add_argument(
        "--watchdog",
        type=float,
        default=0.5,
        help="seconds without a valid command before zero velocity (default 0.5)",
    )
    p.add_argument(
        "--retransmit",
        type=float,
        default=0.05,
        help="lockstep: re-publish the state after this many seconds of silence (default 0.05)",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="wall clock: the control thread at SCHED_FIFO priority where the OS allows "
        "(root or CAP_SYS_NICE; said otherwise), the set-up's objects frozen out of the "
        "garbage collector",
    )


def _add_autonomous_args(p) -> None:
    g = p.add_argument_group(
        "autonomous pair (no coordinator: the two agents agree on a session between them, "
        "each runs its decentralized half and records itself; docs/network.md)"
    )
    g.add_argument(
        "--autonomous",
        action="store_true",
        help="pair with the other agent peer to peer instead of waiting for a coordinator "
        "(the scenario's network.mode must be decentralized)",
    )
    g.add_argument(
        "--record",
        type=Path,
        metavar="DIR",
        help="record each session in DIR/session-<epoch>/ as it runs (states, the peer's "
        "states heard, the outcome); 'rendezvous collect' merges the arm's and the base's",
    )
    g.add_argument(
        "--peer-timeout",
        type=float,
        default=5.0,
        help="seconds of the peer's silence that end the session (default 5; the watchdog "
        "stops the robot before)",
    )
    g.add_argument(
        "--once",
        action="store_true",
        help="exit after the first session however it ended (exit code 1 when the peer was "
        "lost); default: a session that did not complete waits for a fresh handshake",
    )


def agent_parser(role: str) -> argparse.ArgumentParser:
    from common.config.cliargs import add_scenario_args, add_security_args, add_zenoh_args

    p = argparse.ArgumentParser(
        prog=f"rendezvous agent {role}",
        description=f"The {role} agent: owns the simulated {role}, waits for a coordinator to "
        "claim it for a session (the same scenario on both ends, one coordinator at a time), "
        "then publishes its state every tick on rendezvous/<pair>/" + role + "/state, applies "
        "the latest valid command of that session from rendezvous/<pair>/" + role + "/cmd "
        "within the driver's safety limits, and stops the robot when commands stop coming "
        "(watchdog). Exits on a shutdown command, SIGINT or SIGTERM, or (exit code 2) when a "
        "coordinator's scenario differs from its own.",
    )
    add_scenario_args(p, "thesis-offline")
    add_zenoh_args(
        p,
        listen_help="endpoint to listen on, e.g. tls/127.0.0.1:7448 (repeatable; default none: "
        "the agent is then a Zenoh client of the endpoint it connects to)",
        connect_help="endpoint to connect to, e.g. tls/127.0.0.1:7447 (repeatable)",
    )
    add_security_args(p, robot=True)
    p.add_argument(
        "--keys-stdin",
        action="store_true",
        help="read this agent's key material from stdin (how 'rendezvous run' hands its "
        "ephemeral keys to the agents it spawns: never on a disk)",
    )
    p.add_argument(
        "--clock",
        choices=CLOCKS,
        help="lockstep (sim) or real time (wall); default sim, wall with --plant ros2",
    )
    p.add_argument(
        "--plant",
        choices=plants(),
        help="the robot: kinematic or mujoco (simulated by this process) or ros2 (a ROS 2 "
        "robot over its topics, the scenario's [ros2]; needs the ros2 extra) (sim.plant)",
    )
    if role == "base":
        p.add_argument(
            "--base",
            choices=base_models(),
            help="vehicle model (default: base.model); all are driven through (v, ω)",
        )
    _add_runtime_args(p)
    g = p.add_argument_group(
        "decentralized mode (network.mode = decentralized): the scheme this robot runs"
    )
    g.add_argument("--scheme", choices=SCHEMES, default="online", help="default online")
    g.add_argument("--variant", choices=VARIANTS, default="thesis", help="online variant")
    g.add_argument("--arm-law", choices=arm_law_names(), help="offline arm law")
    g.add_argument("--planner", choices=planners(), help="offline planner")
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=30.0,
        help="seconds to keep trying to reach the --connect endpoint (default 30)",
    )
    _add_autonomous_args(p)
    p.add_argument("--quiet", action="store_true", help="do not log the end-of-run line")
    p.add_argument(
        "--clock-offset",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="fault injection: this agent's wall clock runs SECONDS ahead (negative: behind) "
        "of the host's, to study a skewed host (a coordinator refuses beyond 0.1 s under the "
        "wall clock)",
    )
    p.add_argument(
        "--exit-with-coordinator",
        action="store_true",
        help="exit when the coordinator's liveliness token disappears (default: hold zero "
        "velocity until a coordinator claims the pair again)",
    )
    return p


def _description(role: str, sc, args) -> dict:
    """What this agent's run is, for the session handshake."""
    from common.assembly.network import network_config
    from common.net.session import describe

    run = {}
    if role == "base" or args.autonomous:  # the pair: both say the base's model
        run["base_model"] = getattr(args, "base", None) or sc.base.model
    if args.autonomous:
        run["autonomous"] = True
    if network_config(sc).mode == "decentralized":
        run.update(scheme=args.scheme, variant=args.variant,
                   arm_law=args.arm_law or sc.arm_control.law,
                   planner=args.planner or sc.planner.method)  # fmt: skip
    return describe(sc.to_dict(), args.clock, **run)


def main(role: str, make_adapter, argv=None) -> int:
    """Entry point of ``rendezvous agent ROLE`` / ``python -m agents.ROLE``."""
    from common.config.cliargs import scenario_from_args, security_from_args
    from common.core.errors import ConfigError, RendezvousError
    from common.net.transport import ZenohBus, lease_for, open_with_retry, zenoh_config
    from common.security.auth import SecureBus
    from common.security.policy import acl_config
    from common.sim.robots import clock_for

    args = agent_parser(role).parse_args(argv)
    adapter = None
    try:
        if not args.watchdog > 0 or not args.retransmit > 0 or not args.peer_timeout > 0:
            raise ConfigError("--watchdog, --retransmit and --peer-timeout must be > 0")
        Keys(args.pair)
        if not math.isfinite(args.clock_offset) or abs(args.clock_offset) > 86400:
            raise ConfigError("--clock-offset must be a number of seconds within a day")
        if args.clock_offset:
            from common.net.messages import set_clock_offset

            set_clock_offset(args.clock_offset)
        sec = security_from_args(args, role)
        if args.plant:
            args.overrides = [*args.overrides, f'sim.plant="{args.plant}"']
        sc = scenario_from_args(args)
        args.clock = clock_for(sc, args.clock)
        _check_autonomous(sc, args)
        adapter = make_adapter(sc, args)
        if sc.sim.compiled and args.clock == "wall":  # the kernels' first calls, not a tick's
            from common.compiled.fastsim import warm_ticks

            warm_ticks()
        opts = AgentOptions(
            role=role,
            pair=args.pair,
            clock=args.clock,
            dt=sc.sim.dt,
            watchdog=args.watchdog,
            retransmit=args.retransmit,
            exit_with_coordinator=args.exit_with_coordinator,
            realtime=args.realtime,
            description=_description(role, sc, args),
        )
        # an agent that only connects is a client of what it connects to (the coordinator
        # or a router), which then routes between the agents too; one that listens is a peer
        mode = "peer" if args.listen else "client"

        # an agent that listens is a hub: it enforces the pair's access control for
        # every identity that connects to it, as the router does
        acl = acl_config([args.pair], "router") if sec.tls and args.listen else None

        def conf():
            return zenoh_config(args.listen, args.connect, args.zenoh_config, mode, sec, acl,
                                lease_ms=lease_for(args.clock))  # fmt: skip

        bus = SecureBus(open_with_retry(ZenohBus, conf, args.connect_timeout, role), sec.secret())
    except ConfigError as exc:
        _close(adapter)
        print(f"rendezvous agent {role}: error: {exc}", file=sys.stderr)
        return 2
    except RendezvousError as exc:
        _close(adapter)
        print(f"rendezvous agent {role}: error: {exc}", file=sys.stderr)
        return 1
    try:
        agent = _agent(role, sc, args, bus, adapter, opts)
        agent.install_signal_handlers()
        agent.exit_guarantee = 10.0
        return agent.run()
    except RendezvousError as exc:
        print(f"rendezvous agent {role}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        _close(adapter)
        bus.close()


def _agent(role: str, sc, args, bus, adapter, opts):
    """The agent of this command line: claimed by a coordinator, or one of an autonomous
    pair."""
    log = (lambda msg: None) if args.quiet else None
    if not args.autonomous:
        return Agent(adapter, bus, opts, lambda: make_policy(role, sc, args, bus, adapter), log)
    from agents.autonomous import AutonomousAgent
    from common.assembly.setup import started_from

    return AutonomousAgent(
        adapter, bus, opts,
        lambda start: autonomous_session(role, sc, args, bus, adapter, start), log,
        record=args.record, peer_timeout=args.peer_timeout, once=args.once,
        replans=lambda start: started_from(sc, *start) is not None,
    )  # fmt: skip


def _check_autonomous(sc, args) -> None:
    """The autonomous pair runs the decentralized scheme, and records where it is told."""
    from common.assembly.network import network_config
    from common.core.errors import ConfigError

    if not args.autonomous:
        if args.record is not None or args.once:
            raise ConfigError("--record and --once are for --autonomous agents (a coordinator "
                              "records the runs it drives)")  # fmt: skip
        return
    if network_config(sc).central:
        raise ConfigError("--autonomous runs the decentralized scheme: network.mode = "
                          "decentralized (--set 'network.mode=\"decentralized\"')")  # fmt: skip
    if args.record is not None:
        try:
            args.record.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--record {args.record}: {exc.strerror or exc}") from None


def _close(adapter) -> None:
    if adapter is not None:
        adapter.close()


def make_policy(role: str, sc, args, bus, adapter):
    """What the agent applies each tick: the command as it came (no network in the
    loop), the command through its faulted link (centralized), or its own half of the
    scheme (decentralized)."""
    from agents.policies import DirectPolicy, InboxPolicy
    from common.assembly.network import network_config

    cfg = network_config(sc)
    if cfg.plain:
        return DirectPolicy(role)
    if cfg.central:
        return InboxPolicy(role, cfg)
    from agents.local import ArmLocalPolicy, BaseLocalPolicy
    from common.assembly.setup import setup

    base = getattr(args, "base", None)
    st = setup(sc, args.scheme, args.arm_law, base, args.planner, args.variant)
    keys = Keys(args.pair)
    if role == "arm":
        return ArmLocalPolicy(bus, keys, st, adapter.plant.read)
    return BaseLocalPolicy(
        bus, keys, st, adapter.plant.read, adapter, clock=args.clock, realtime=args.realtime
    )


def autonomous_session(role: str, sc, args, bus, adapter, start):
    """An autonomous agent's half of the scheme for one session, re-planned from
    ``start = (arm q, base pose)`` where the robots stand away from the scenario's (None:
    its own start), and what its record says of the run."""
    from agents.local import ArmLocalPolicy, BaseLocalPolicy
    from common.assembly.setup import setup, started_from

    if start is not None:
        sc = started_from(sc, *start) or sc
    st = setup(sc, args.scheme, args.arm_law, getattr(args, "base", None), args.planner,
               args.variant)  # fmt: skip
    keys = Keys(args.pair)
    if role == "arm":
        policy = ArmLocalPolicy(bus, keys, st, adapter.plant.read)
    else:
        policy = BaseLocalPolicy(bus, keys, st, adapter.plant.read, adapter, clock=args.clock,
                                 realtime=args.realtime)  # fmt: skip
    from dataclasses import asdict

    meta = {"scenario": sc.to_dict(), "source": sc.source, "spec": asdict(st.spec),
            "n_steps": st.controller.n_steps, "dt": st.controller.dt, "nq": st.arm.nq,
            "nu": len(st.base.command)}  # fmt: skip
    return policy, meta
