"""The ceilings a lockstep run is measured against (``rendezvous bench run``): a bare
two-process Zenoh ping-pong and a bare three-process lockstep (a hub and two robots),
with the lockstep's payload sizes and QoS. The echo side is ``python -m
coordinator.run.pingpong ENDPOINT KEYS_DIR|- PAIR [ROLE]``."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

__all__ = ["lockstep_ceiling", "paced_lockstep", "pingpong"]

PING, PONG = "ping", "pong"
COMMAND_BYTES, STATE_BYTES = 180, 260  # a sealed arm command and arm state, about


def _bus(endpoint: str, keys: Path | None, pair: str, listen: bool, role: str = "arm"):
    from common.net.transport import ZenohBus, zenoh_config
    from common.security.policy import Security, acl_config

    role = "coordinator" if listen else role
    sec = Security(role, pair, keys, hub="router" if listen else "coordinator")
    acl = None
    if listen and keys is not None:  # the hub, as in a run: each robot its pings and pongs
        acl = acl_config([pair], "coordinator")
        for rule in acl["rules"]:
            for robot in ("arm", "base"):
                if not rule["id"].startswith(f"{robot}-"):
                    continue
                if "put" in rule["messages"]:
                    rule["key_exprs"] += [f"rendezvous/{pair}/{PONG}",
                                          f"rendezvous/{pair}/{robot}/{PONG}"]  # fmt: skip
                if "declare_subscriber" in rule["messages"]:
                    rule["key_exprs"] += [f"rendezvous/{pair}/{PING}",
                                          f"rendezvous/{pair}/{robot}/{PING}"]  # fmt: skip
    ep = [endpoint]
    conf = zenoh_config(ep if listen else [], [] if listen else ep, None,
                        "peer" if listen else "client", sec, acl)  # fmt: skip
    return ZenohBus(conf)


def _echo(endpoint: str, keys: str, pair: str, role: str = "") -> None:
    """Answer every ping with a state-sized pong (``role``: a robot of the three-process
    lockstep, on its own keys; empty: the ping-pong's one echo)."""
    bus = _bus(endpoint, None if keys == "-" else Path(keys), pair, False, role or "arm")
    at = f"rendezvous/{pair}/{role}/" if role else f"rendezvous/{pair}/"
    pong = bus.publisher(at + PONG, "state")
    done = threading.Event()

    def on_ping(key, payload):
        if payload == b"stop":
            done.set()
            return
        pong(b"s" * STATE_BYTES)

    bus.subscribe(at + PING, on_ping)
    print("ready", flush=True)
    done.wait(120)
    bus.close()


def pingpong(n: int = 3000, keys: Path | None = None, pair: str = "pingpong") -> dict:
    """``n`` sequential round trips (command-sized ping, state-sized pong) between this
    process and a child; TLS and access control when ``keys`` is given."""
    from common.net.transport import free_port

    endpoint = f"{'tls' if keys else 'tcp'}/127.0.0.1:{free_port()}"
    bus = _bus(endpoint, keys, pair, listen=True)
    got = threading.Event()
    bus.subscribe(f"rendezvous/{pair}/{PONG}", lambda k, p: got.set())
    child = subprocess.Popen(
        [sys.executable, "-m", "coordinator.run.pingpong", endpoint, str(keys or "-"), pair],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    ping = bus.publisher(f"rendezvous/{pair}/{PING}", "command")
    try:
        child.stdout.readline()  # ready
        rtts = []
        for k in range(n + 200):  # the first 200: warm-up
            got.clear()
            t0 = time.perf_counter()
            ping(b"c" * COMMAND_BYTES)
            if not got.wait(2.0):
                continue
            if k >= 200:
                rtts.append(time.perf_counter() - t0)
        ping(b"stop")
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
        bus.close()
    total = sum(rtts)
    return {
        "round_trips": len(rtts),
        "per_s": len(rtts) / total if total else 0.0,
        "p50_s": sorted(rtts)[len(rtts) // 2] if rtts else None,
        "tls": keys is not None,
    }


class _Hub:
    """This process as the hub of the bare three-process lockstep: two children (arm,
    base) started, each answering a command-sized ping with a state-sized pong;
    :meth:`tick` pings both and waits for both answers. A context manager: the children
    are told to stop (killed if they do not) and the bus closed on leaving."""

    def __init__(self, keys: Path | None, pair: str):
        from common.net.transport import free_port

        self.endpoint = f"{'tls' if keys else 'tcp'}/127.0.0.1:{free_port()}"
        self.keys, self.pair = keys, pair
        self.bus = _bus(self.endpoint, keys, pair, listen=True)
        self.cond = threading.Condition()
        self.heard: set = set()
        self.children: list = []
        self.pings: dict = {}

    def _on_pong(self, role):
        def callback(key, payload):
            with self.cond:
                self.heard.add(role)
                self.cond.notify()

        return callback

    def __enter__(self):
        try:
            for role in ("arm", "base"):
                at = f"rendezvous/{self.pair}/{role}/"
                self.bus.subscribe(at + PONG, self._on_pong(role))
                self.pings[role] = self.bus.publisher(at + PING, "command")
                self.children.append(subprocess.Popen(
                    [sys.executable, "-m", "coordinator.run.pingpong", self.endpoint,
                     str(self.keys or "-"), self.pair, role], stdout=subprocess.PIPE, text=True,
                ))  # fmt: skip
            for child in self.children:
                child.stdout.readline()  # ready
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def tick(self) -> bool:
        """One tick: both pinged, both answers awaited (False: not within 2 s)."""
        with self.cond:
            self.heard.clear()
        for ping in self.pings.values():
            ping(b"c" * COMMAND_BYTES)
        with self.cond:
            return self.cond.wait_for(lambda: len(self.heard) == 2, timeout=2.0)

    def __exit__(self, *exc) -> None:
        try:
            for ping in self.pings.values():
                ping(b"stop")
            for child in self.children:
                child.wait(timeout=10)
        except Exception:  # a child that does not stop is killed below
            pass
        finally:
            for child in self.children:
                if child.poll() is None:
                    child.kill()
            self.bus.close()


def lockstep_ceiling(n: int = 3000, keys: Path | None = None, pair: str = "pingpong") -> dict:
    """The bare three-process lockstep: this process (the hub) puts a command-sized ping
    to each of two children (arm, base), each answers with a state-sized pong, and the
    next tick starts when both came — the run's message pattern with nothing else (no
    envelope, no codec, no recorder, no control law). ``n`` ticks after 200 of warm-up;
    TLS and access control when ``keys`` is given."""
    with _Hub(keys, pair) as hub:
        ticks, t_start = 0, None
        for k in range(n + 200):
            if k == 200:
                t_start = time.perf_counter()
            if hub.tick() and k >= 200:
                ticks += 1
        elapsed = time.perf_counter() - t_start
    return {"ticks": ticks, "per_s": ticks / elapsed if elapsed else 0.0, "tls": keys is not None}


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux: /proc)."""
    import os

    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def paced_lockstep(hz: float = 100.0, seconds: float = 5.0, keys: Path | None = None,
                   pair: str = "paced") -> dict:  # fmt: skip
    """The bare three-process lockstep of :func:`lockstep_ceiling` at a fixed rate (each
    tick starts at ``k / hz`` of real time), for the CPU it costs: this process (the hub)
    and its two children over ``seconds`` after 2 s of warm-up, in fractions of one core —
    what a pair of the run (a coordinator and two agents) is measured against."""
    with _Hub(keys, pair) as hub:
        warm, n = int(2 * hz), int((2 + seconds) * hz)
        t0, before, ticks = time.monotonic(), None, 0
        for k in range(n):
            if k == warm:
                before = (time.process_time(), [_cpu_s(c.pid) for c in hub.children])
            while (left := t0 + k / hz - time.monotonic()) > 0:
                time.sleep(left)
            ticks += hub.tick() and k >= warm
        elapsed = time.monotonic() - (t0 + warm / hz)
        own = (time.process_time() - before[0]) / elapsed
        peers = [
            (_cpu_s(c.pid) - b) / elapsed for c, b in zip(hub.children, before[1], strict=True)
        ]
    return {"hz": hz, "ticks": ticks, "hub": own, "arm": peers[0], "base": peers[1],
            "total": own + sum(peers), "tls": keys is not None}  # fmt: skip


if __name__ == "__main__":  # pragma: no cover - the echo child
    _echo(*sys.argv[1:5])
