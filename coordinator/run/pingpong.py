"""A bare two-process Zenoh ping-pong with the lockstep's payload sizes and QoS — the
ceiling a lockstep run is measured against (``rendezvous bench run``). The echo side is
``python -m coordinator.run.pingpong ENDPOINT KEYS_DIR|- PAIR``."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

__all__ = ["pingpong"]

PING, PONG = "ping", "pong"
COMMAND_BYTES, STATE_BYTES = 180, 260  # a sealed arm command and arm state, about


def _bus(endpoint: str, keys: Path | None, pair: str, listen: bool):
    from common.net.transport import ZenohBus, zenoh_config
    from common.security.policy import Security, acl_config

    role = "coordinator" if listen else "arm"
    sec = Security(role, pair, keys)
    acl = None
    if listen and keys is not None:  # the hub, as in a run: the arm may put its pongs
        acl = acl_config([pair], "coordinator")
        for rule in acl["rules"]:
            if rule["id"].startswith("arm-") and "put" in rule["messages"]:
                rule["key_exprs"].append(f"rendezvous/{pair}/{PONG}")
            if rule["id"].startswith("arm-") and "declare_subscriber" in rule["messages"]:
                rule["key_exprs"].append(f"rendezvous/{pair}/{PING}")
    ep = [endpoint]
    conf = zenoh_config(ep if listen else [], [] if listen else ep, None,
                        "peer" if listen else "client", sec, acl)  # fmt: skip
    return ZenohBus(conf)


def _echo(endpoint: str, keys: str, pair: str) -> None:
    bus = _bus(endpoint, None if keys == "-" else Path(keys), pair, listen=False)
    pong = bus.publisher(f"rendezvous/{pair}/{PONG}", "state")
    done = threading.Event()

    def on_ping(key, payload):
        if payload == b"stop":
            done.set()
            return
        pong(b"s" * STATE_BYTES)

    bus.subscribe(f"rendezvous/{pair}/{PING}", on_ping)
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


if __name__ == "__main__":  # pragma: no cover - the echo child
    _echo(*sys.argv[1:4])
