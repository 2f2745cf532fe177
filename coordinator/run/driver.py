"""The orchestration of ``rendezvous run``: spawn the agents (or join those started
separately), wait for their liveliness, run the coordinator
(:mod:`coordinator.run.central`), gather the statistics, tear everything down."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from common.control.run import Setup
from common.core.keys import ROLES
from common.core.realtime import frozen_setup
from common.sim.recorder import Recorder, Trajectory
from common.sim.summary import RunSummary, physics_report, summarize
from coordinator.run.central import Coordinator, RunFailedError

__all__ = [
    "RunFailedError",
    "RunInterruptedError",
    "RunOptions",
    "run_distributed",
    "run_session",
    "session_material",
]


# the default --tick-timeout by clock: in lockstep nothing is late, and a tick in which the
# base agent plans a route (≈ 1 s of CPU) takes seconds on a loaded machine; under the wall
# clock a robot silent for long is a fault (its watchdog stopped it after --watchdog)
TICK_TIMEOUT = {"sim": 30.0, "wall": 5.0}


@dataclass
class RunOptions:
    """How ``rendezvous run`` runs (seconds)."""

    clock: str = "sim"
    pair: str = "pair0"
    zenoh_config: Path | None = None
    spawn: bool = True
    listen: list = field(default_factory=list)
    connect: list = field(default_factory=list)
    wait: float = 30.0  # for the agents' liveliness
    tick_timeout: float | None = None  # silence after which the run fails (None: TICK_TIMEOUT)
    retransmit: float = 0.05
    watchdog: float = 0.5
    agent_args: list = field(default_factory=list)  # scenario arguments for spawned agents
    log: object = None
    progress: object = None  # progress(done, total) every 100 ticks
    listener: object = None  # listener(trajectory, i) once row i is recorded (run --live)
    keys: Path | None = None  # a keys folder ('rendezvous keys'); None: see run_distributed
    insecure: bool = False
    unsigned: bool = False  # no pair secret at all (loopback only)
    material: dict | None = None  # role -> in-memory key material (the spawned default)
    describe: object = None  # role -> the run's description for the session claim
    verbose: bool = False  # say on stderr when the agents joined and the run starts
    realtime: bool = False  # wall clock: the control threads at SCHED_FIFO (common.core.realtime)
    hub: str = "router"  # whose certificate the --connect endpoint presents (--hub)

    def __post_init__(self):
        if self.tick_timeout is None:
            self.tick_timeout = TICK_TIMEOUT.get(self.clock, TICK_TIMEOUT["wall"])


# ------------------------------------------------------------------ processes
def _die_with_parent():  # pragma: no cover - runs in the child before exec
    """Linux: the child gets SIGTERM when the coordinator dies, even by SIGKILL."""
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def spawn_agent(role: str, opts: RunOptions, endpoint: str | None, base_model: str | None):
    """Start agent ``role``; with in-memory key material, hand it its part on its stdin
    (a pipe: the material is on no disk and in no argument or environment)."""
    cmd = [sys.executable, "-m", f"agents.{role}", "--pair", opts.pair, "--clock", opts.clock]
    if opts.realtime:
        cmd += ["--realtime"]
    if opts.keys is not None:
        cmd += ["--keys", str(opts.keys)]
    if opts.material is not None:
        cmd += ["--keys-stdin"]
    if opts.insecure:
        cmd += ["--insecure"]
    if opts.unsigned:
        cmd += ["--unsigned"]
    cmd += [
        "--exit-with-coordinator",
        "--quiet",
        "--watchdog",
        str(opts.watchdog),
        "--retransmit",
        str(opts.retransmit),
    ]
    if opts.zenoh_config is not None:
        cmd += ["--zenoh-config", str(opts.zenoh_config)]
    elif endpoint is not None:
        cmd += ["--connect", endpoint]
        cmd += ["--hub", "coordinator"]  # the coordinator's own endpoint: it is their hub
    if role == "base" and base_model:
        cmd += ["--base", base_model]
    cmd += list(opts.agent_args)
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL if opts.material is None else subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        env=env,
    )
    proc.relay = _Relay(proc.stderr)
    if opts.material is not None:
        import msgpack

        try:
            proc.stdin.write(msgpack.packb(opts.material[role], use_bin_type=True))
            proc.stdin.close()
        except OSError:  # it died at start: its exit code says why
            pass
    return proc


class _Relay(threading.Thread):
    """A spawned agent's stderr, passed on to the coordinator's line by line as it comes;
    it keeps the agent's last ``error:`` line, which a run that lost the agent names."""

    def __init__(self, stream):
        super().__init__(name="agent-stderr", daemon=True)
        self.stream, self.error = stream, ""
        self.start()

    def run(self) -> None:
        for raw in iter(self.stream.readline, b""):
            line = raw.decode("utf-8", "replace")
            if ": error: " in line:
                self.error = line.split(": error: ", 1)[1].strip()
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.write(line)
                sys.stderr.flush()
        self.stream.close()


def agent_error(procs: dict, role: str | None) -> str:
    """The last error line agent ``role`` said before it exited (empty: none)."""
    proc = procs.get(role)
    relay = getattr(proc, "relay", None)
    if relay is None:
        return ""
    relay.join(timeout=5.0)  # it exited: what it said is read to the end
    return relay.error


EXIT_GRACE = 15.0  # s a spawned agent has to exit after the shutdown, before SIGTERM


def terminate(procs: dict, grace: float = EXIT_GRACE) -> dict:
    """Wait for the agents to exit, then SIGTERM, then SIGKILL; returns exit codes. An
    agent told to shut down exits at once; a loaded machine may take seconds to let it
    close its session and its plant (3 s was once too short: exit code -15 for a run that
    met), so ``grace`` is generous — it costs nothing to an agent that has exited."""
    deadline = time.monotonic() + grace
    for p in procs.values():
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
    for p in procs.values():
        if p.poll() is None:
            p.terminate()
    for p in procs.values():
        try:
            p.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return {r: p.returncode for r, p in procs.items()}


def _endpoints(opts: RunOptions, tls: bool):
    """``(endpoint the spawned agents connect to, endpoints to listen on)``."""
    listen = list(opts.listen)
    if opts.zenoh_config is None and not listen and not opts.connect:
        from common.net.transport import free_port

        endpoint = f"{'tls' if tls else 'tcp'}/127.0.0.1:{free_port()}"
        return endpoint, [endpoint]
    return (listen[0] if listen else None), listen


def _describe(st: Setup, opts: RunOptions):
    """What each agent must run alike (:func:`common.net.session.describe`)."""
    from common.net.session import describe

    run = {}
    if not st.network.central:
        run = {"scheme": st.scheme, "variant": st.variant, "arm_law": st.arm_law,
               "planner": st.planner}  # fmt: skip

    def of(role: str) -> dict:
        extra = {"base_model": st.base_model} if role == "base" else {}
        return describe(st.sc.to_dict(), opts.clock, **run, **extra)

    return of


def session_material(opts: RunOptions) -> dict | None:
    """A spawned run without ``--keys`` is signed without set-up: ephemeral key material
    (a CA, the three identities, the pair secret) made in memory and handed to the
    agents on their stdin — nothing on a disk, so nothing a SIGKILL could leave behind.
    Its own hub on loopback speaks TLS; with ``--listen``/``--connect`` or
    ``--insecure`` the transport is tcp, still every message signed. ``--unsigned``
    alone removes the signing."""
    if not opts.spawn or opts.keys is not None or opts.zenoh_config is not None:
        return None
    if opts.unsigned:
        return None
    from common.security.pki import ephemeral_material

    tls = not (opts.listen or opts.connect or opts.insecure)
    return {role: {**m, "tls": tls} for role, m in ephemeral_material(opts.pair).items()}


def _open_bus(st: Setup, opts: RunOptions, listen: list):
    """The coordinator's authenticated bus for a fresh session epoch; when it listens
    with TLS it is the hub and enforces the pair's access control."""
    from common.net.transport import ZenohBus, lease_for, open_with_retry, zenoh_config
    from common.security.auth import SecureBus, new_epoch
    from common.security.policy import Security, acl_config

    material = opts.material["coordinator"] if opts.material is not None else None
    sec = Security("coordinator", opts.pair, opts.keys, opts.insecure, material,
                   opts.unsigned, opts.hub).check()  # fmt: skip
    acl = acl_config([opts.pair], "coordinator") if sec.tls and listen else None

    def conf():
        return zenoh_config(listen, opts.connect, opts.zenoh_config, "peer", sec, acl,
                            lease_ms=lease_for(opts.clock))  # fmt: skip

    if listen or not (opts.connect or opts.zenoh_config):
        bus = ZenohBus(conf())
    else:  # a hub (router) started after the coordinator is waited for, as the agents do
        bus = open_with_retry(ZenohBus, conf, opts.wait, "coordinator")
    return SecureBus(bus, sec.secret(), new_epoch())


class Interrupted(Exception):  # noqa: N818 - a signal, not an error
    """SIGINT or SIGTERM arrived during the run."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class RunInterruptedError(RunFailedError):
    """Interrupted before anything was recorded."""

    def __init__(self, message: str, signum: int):
        super().__init__(message)
        self.signum = signum


def signal_cause(exc: BaseException, kind: type):
    """The exception of ``kind`` behind ``exc`` (its causes and contexts), or None: a
    signal handler's exception raised while a numba kernel called back into Python (it
    unpickles its constants there) reaches the caller as a SystemError caused by it."""
    seen: set = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


@contextlib.contextmanager
def _interruptible():
    """SIGINT and SIGTERM raise :class:`Interrupted` in the run (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.getsignal(s) for s in sigs}

    def handler(signum, frame):
        raise Interrupted(signum)

    for s in sigs:
        signal.signal(s, handler)
    try:
        yield
    finally:
        for s in sigs:
            signal.signal(s, old[s])


def run_distributed(st: Setup, opts: RunOptions) -> tuple[Trajectory, RunSummary]:
    """Spawn (or join) the agents, run the scheme, tear everything down.

    Returns ``(trajectory, summary)``; the summary has ``failure`` set when the run
    could not complete (its trajectory then stops at the failing tick) — also when
    SIGINT or SIGTERM interrupts it: what was recorded is returned, not lost.
    """
    _, T, summary = run_session(st, opts)
    return T, summary


def run_session(st: Setup, opts: RunOptions) -> tuple[Setup, Trajectory, RunSummary]:
    """:func:`run_distributed`, also returning the set-up that ran: ``st``, or the one
    re-planned from where the robots stood when this coordinator took over."""
    material = session_material(opts)
    opts = replace(opts, material=material, describe=opts.describe or _describe(st, opts))
    return _run(st, opts)


def _run(st: Setup, opts: RunOptions) -> tuple[Setup, Trajectory, RunSummary]:
    t0 = time.perf_counter()
    tls = not opts.insecure and (
        opts.keys is not None or (opts.material is not None and opts.material["arm"]["tls"])
    )
    endpoint, listen = _endpoints(opts, tls)
    bus = _open_bus(st, opts, listen)
    procs: dict = {}
    failure = None
    rec = Recorder(st, opts.progress, opts.listener)
    startup = run_s = 0.0
    coord = shots = None
    try:
        coord = Coordinator(st, bus, opts)
        if opts.spawn:
            for role in ROLES:
                procs[role] = spawn_agent(role, opts, endpoint, st.base_model)
        if st.sc.sim.compiled and opts.clock == "wall":  # while they start: not a tick's
            from common.compiled.fastsim import warm_ticks

            warm_ticks()
        t_join = t_run = time.perf_counter()
        try:
            with _interruptible():
                coord.wait_for_agents(opts.wait, procs)
                st, rec = _take_over(st, coord, rec, opts)
                from common.assembly.routing import routes_off_the_tick

                routes_off_the_tick(st.controller, opts.clock)
                startup = time.perf_counter() - t_join
                if opts.verbose:
                    n, clock = st.controller.n_steps, opts.clock
                    coord.log(f"both agents joined pair {opts.pair} ({startup:.2f} s): "
                              f"running {n} ticks, {clock} clock")  # fmt: skip
                t_run = time.perf_counter()
                ticks = coord.run_lockstep if opts.clock == "sim" else coord.run_wall
                with frozen_setup():
                    failure = ticks(rec)
        except Interrupted as exc:
            failure = coord.interrupted(rec, exc.signum)
        except SystemError as exc:  # raised within a compiled kernel's call back into Python
            cause = signal_cause(exc, Interrupted)
            if cause is None:
                raise
            failure = coord.interrupted(rec, cause.signum)
        run_s = time.perf_counter() - t_run
        agent_stats = coord.query_stats()
        if "camera" in ((agent_stats.get("base") or {}).get("network") or {}):
            shots = _camera_shots(coord)
        _shut_down(coord)
        transport = coord.transport_stats()
    finally:
        codes = terminate(procs) if procs else {}
        if coord is not None:
            coord.close()
        bus.close()
    T = rec.trajectory()
    if failure is not None:
        said = agent_error(procs, failure.get("agent"))
        if said and said not in failure["reason"]:  # why it left, in its own words
            failure = {**failure, "reason": f"{failure['reason']}: {said}", "agent_error": said}
    if rec.rows == 0:
        if failure and "signal" in failure:
            raise RunInterruptedError(failure["reason"], failure["signal"])
        raise RunFailedError(failure["reason"] if failure else "no state was received")
    summary = summarize(st, T, time.perf_counter() - t0)
    summary.distributed = {
        "clock": opts.clock,
        "pair": opts.pair,
        "spawned": opts.spawn,
        "startup_s": startup,
        "run_s": run_s,
        "ticks_per_s": (rec.rows - 1) / run_s if run_s > 0 else None,
        "agent_exit_codes": codes,
    }
    summary.camera_shots = shots
    _agents_summary(summary, st, coord, transport, agent_stats)
    if failure is not None:
        summary.fail(failure)
    return st, T, summary


def _agents_summary(summary, st: Setup, coord: Coordinator, transport, agent_stats) -> None:
    """What the agents reported into the summary: the transport, physics, the network's
    links and (decentralized: the base agent planned and followed it) the route."""
    summary.transport = {"coordinator": transport, "agents": agent_stats}
    if not st.network.central:
        summary.route = ((agent_stats.get("base") or {}).get("network") or {}).pop("route", None)
    summary.physics = physics_report(
        *(((agent_stats.get(r) or {}).get("physics")) or {} for r in ROLES)
    )
    if not st.network.plain:
        _network_summary(summary, st, coord, agent_stats)


def _camera_shots(coord: Coordinator, pages: int = 10_000) -> list | None:
    """The base agent's recorded camera frames, for ``run.mcap``: asked for page by page
    (each reply under the bus's limit) on its stats key; what could not be had is said
    and left out, never a failure of the run."""
    import msgpack

    shots, start, key = [], 0, coord.keys.stats("base")
    for _ in range(pages):  # a bound far above a run's pages
        replies = coord.bus.query(key, msgpack.packb({"camera_shots": start}), timeout=2.0)
        try:
            page = msgpack.unpackb(replies[0], raw=False)
            shots += [s for s in page["shots"] if isinstance(s, dict) and "jpeg" in s]
            start = page["next"]
        except (IndexError, KeyError, TypeError, ValueError, msgpack.UnpackException):
            coord.log(f"the base's camera frames from {start} on could not be had; "
                      "run.mcap holds the ones before")  # fmt: skip
            return shots or None
        if start is None:
            return shots
    return shots


def _shut_down(coord: Coordinator, bound: float = 3.0) -> None:
    """Shut the agents down and see them go: the command is re-sent until each agent's
    liveliness token is gone (at most ``bound`` seconds), so one lost message does not
    leave an agent waiting, holding its robot, for a coordinator that will never come —
    the next one would take it over from where this run left it."""
    deadline = time.monotonic() + bound
    while True:
        with coord.cond:
            left = [role for role, r in coord.robots.items() if r.alive]
        if not left or time.monotonic() >= deadline:
            break
        coord.stop_all("shutdown", left)
        with coord.cond:
            coord.cond.wait_for(
                lambda roles=left: not any(coord.robots[r].alive for r in roles), 0.25
            )
    if left:
        coord.log(f"the {' and '.join(left)} agent(s) did not leave within {bound:g} s of "
                  "the shutdown command")  # fmt: skip


def _take_over(st: Setup, coord: Coordinator, rec: Recorder, opts: RunOptions):
    """A coordinator that claims robots standing elsewhere than the scenario's start (it
    takes over from one that died) re-plans from where they stand: the scenario with
    their configuration and pose as the start, so time-indexed references (the arm laws
    that replay a plan, the approach profile) begin there instead of commanding back to
    the old start. Returns the set-up and recorder to run."""
    start = coord.start_states()
    if start is None or not st.network.central:  # decentralized: each robot's own half
        return st, rec
    q, pose = start
    from common.assembly.setup import setup, started_from

    sc = started_from(st.sc, q, pose, "taken over")
    if sc is None:
        return st, rec
    new = setup(sc, st.spec)
    coord.log(f"taking over: the robots stand away from the scenario's start; re-planned "
              f"from where they are (base at {pose[0]:.3f}, {pose[1]:.3f} m)")  # fmt: skip
    coord.retarget(new)
    return new, Recorder(new, opts.progress, opts.listener)


def _network_summary(summary: RunSummary, st: Setup, coord: Coordinator, agent_stats) -> None:
    """The links as the coordinator's views and each agent's policy saw them."""
    links = coord.unit.stats() if coord.unit is not None else {}
    trips = 0
    camera: dict = {}
    for role in ROLES:
        network = (agent_stats.get(role) or {}).get("network") or {}
        if "camera" in network:  # the base's cameras: where simulate puts them
            camera = {"camera": network["camera"]}
            summary.camera_frames = [tuple(f) for f in network.pop("camera_frames", [])]
        links.update({f"{role}:{k}": v for k, v in network.items() if k != "camera"})
        trips += network.get("link", {}).get("watchdog_trips", 0)
    summary.network = {**st.network.to_dict(), "links": links, **camera, "watchdog_trips": trips}
    if summary.metrics is not None:
        summary.metrics.stalled = trips > 0
