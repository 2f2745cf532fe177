"""``rendezvous run --mode autonomous``: launch an autonomous pair on this machine, wait
for it, collect its records. The launcher is no part of the loop: the agents agree on
their session between them (:mod:`agents.autonomous`), each records itself, and they
finish without it — killed mid-run, the pair still meets, and ``rendezvous collect``
merges the records afterwards."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from common.core.keys import ROLES
from coordinator.run.driver import RunOptions, session_material

__all__ = ["launch"]

POLL = 0.2  # s between looks at the agents


@dataclass
class Launched:
    """What the launcher saw of the pair."""

    records: Path
    exit_codes: dict
    elapsed_s: float


def _agent_cmd(role: str, opts: RunOptions, records: Path, endpoint: str | None) -> list:
    cmd = [sys.executable, "-m", f"agents.{role}", "--pair", opts.pair, "--clock", opts.clock,
           "--autonomous", "--once", "--record", str(records / role), "--watchdog",
           str(opts.watchdog), "--retransmit", str(opts.retransmit), "--quiet"]  # fmt: skip
    if opts.realtime:
        cmd.append("--realtime")
    if opts.keys is not None:
        cmd += ["--keys", str(opts.keys)]
    if opts.material is not None:
        cmd.append("--keys-stdin")
    if opts.insecure:
        cmd.append("--insecure")
    if opts.unsigned:
        cmd.append("--unsigned")
    if opts.zenoh_config is not None:
        cmd += ["--zenoh-config", str(opts.zenoh_config)]
    elif opts.connect:
        for ep in opts.connect:
            cmd += ["--connect", ep]
        cmd += ["--hub", opts.hub]
    elif role == "base":  # the base is the hub on loopback, the arm its client
        cmd += ["--listen", endpoint]
    else:
        cmd += ["--connect", endpoint, "--hub", "base"]
    return cmd + list(opts.agent_args)


def _spawn(cmd: list, material: dict | None) -> subprocess.Popen:
    """An agent that outlives the launcher: no death signal tied to this process, its
    stderr this one's terminal (not a pipe that would break with it)."""
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL if material is None else subprocess.PIPE,
                            env=env)  # fmt: skip
    if material is not None:
        import msgpack

        try:
            proc.stdin.write(msgpack.packb(material, use_bin_type=True))
            proc.stdin.close()
        except OSError:  # it died at start: its exit code says why
            pass
    return proc


def launch(opts: RunOptions, records: Path, log=None) -> Launched:
    """Spawn the two agents of an autonomous pair recording into ``records/<role>``, and
    wait until both have exited (a signal to this process reaches them as the terminal's
    process group; they stop, recording what they did)."""
    from dataclasses import replace

    from common.net.transport import free_port

    material = session_material(opts)
    opts = replace(opts, material=material)
    tls = not opts.insecure and (
        opts.keys is not None or (material is not None and material["arm"]["tls"])
    )
    endpoint = f"{'tls' if tls else 'tcp'}/127.0.0.1:{free_port()}"
    t0 = time.perf_counter()
    procs = {}
    try:
        for role in ("base", "arm"):  # the hub first
            part = None if material is None else material[role]
            procs[role] = _spawn(_agent_cmd(role, opts, records, endpoint), part)
        while any(p.poll() is None for p in procs.values()):
            time.sleep(POLL)
    except KeyboardInterrupt:  # the agents got the terminal's SIGINT too: they stop
        for p in procs.values():
            try:
                p.wait(timeout=15.0)
            except subprocess.TimeoutExpired:
                p.terminate()
        raise
    codes = {r: procs[r].returncode for r in ROLES}
    missing = [r for r in ROLES if not any((records / r).glob("session-*/meta.json"))]
    if missing:
        from coordinator.run.central import RunFailedError

        raise RunFailedError(
            f"the {' and '.join(missing)} agent(s) exited (codes {codes}) before a session "
            "began: their lines above say why"
        )
    return Launched(records, codes, time.perf_counter() - t0)
