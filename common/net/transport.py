"""The only module that imports zenoh: a small bus over a Zenoh session, and an
in-memory bus with the same interface for testing node logic without the runtime.

QoS, chosen deliberately:

- commands: reliable, ``CongestionControl.BLOCK`` (a fast Python publisher loses
  messages under the default DROP), priority ``INTERACTIVE_HIGH``, express (no
  batching: one tick's command must not wait for the next);
- state streams: reliable, express; ``BLOCK`` in lockstep (every state is needed) and
  ``DROP`` in wall-clock runs (a stale state is worth nothing: the newest wins).

The embedded default configuration is peer mode on loopback with explicit listen and
connect endpoints and multicast scouting off (a default-config session with no peer
spends about 0.5 s scouting; an explicit endpoint opens in about 1 ms). Any Zenoh
configuration file (client mode through a router, TLS, access control) can replace it.
"""

from __future__ import annotations

import contextlib
import json
import re
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

from common.core.errors import ConfigError, TransportError

__all__ = [
    "Bus",
    "MemoryBus",
    "MemoryNetwork",
    "TransportError",
    "ZenohBus",
    "free_port",
    "zenoh_config",
]


LEASE_MS = 1000
LOCKSTEP_LEASE_MS = 30000
ACCEPT_TIMEOUT_MS = 2000  # Zenoh's default is 10000
REPLY_LINGER = 0.2  # s a closing session waits after its last query reply went out
"""How long a silent Zenoh session is kept (ms): liveliness tokens of a dead or frozen
process disappear after it. A killed process's sessions close at once (its sockets close);
the lease only judges one that is alive but silent. Under the wall clock that is a robot
to stop (1 s); in lockstep there is no deadline, and a process starved of the CPU on a busy
machine is waited for (LOCKSTEP_LEASE_MS: 30 s of total silence — Zenoh's keep-alives
come from threads of their own, so only a frozen or partitioned process gets there)."""


def lease_for(clock: str) -> int:
    """The Zenoh lease (ms) of a process running under ``clock`` ("sim": lockstep)."""
    return LOCKSTEP_LEASE_MS if clock == "sim" else LEASE_MS


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` now (for loopback endpoints)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def zenoh_config(
    listen=(),
    connect=(),
    config_file: str | Path | None = None,
    mode: str = "peer",
    security=None,
    acl: dict | None = None,
    probe: bool = True,
    lease_ms: int = LEASE_MS,
):
    """A Zenoh config: the file when given (used as it is), else the embedded one —
    explicit endpoints, no multicast scouting, a ``lease_ms`` lease (:func:`lease_for`), and
    with ``security`` (:class:`~common.security.policy.Security`) mutual TLS with its
    identity and, with ``acl``, access control. With ``probe`` (and a keys folder's
    identity) the hubs it connects to are asked who they are first
    (:func:`common.security.hub.check_hubs`: a TransportError while nothing answers, for
    :func:`open_with_retry`)."""
    import zenoh

    if config_file is not None:
        p = Path(config_file)
        if p.is_dir():
            raise ConfigError(f"zenoh config {p} is a folder, not a config file")
        if not p.is_file():
            raise ConfigError(f"zenoh config file not found: {p}")
        try:
            return zenoh.Config.from_file(str(p))
        except Exception as exc:  # zenoh raises its own ZError
            raise ConfigError(f"invalid zenoh config {p}: {zenoh_reason(exc)}") from None
    if mode not in ("peer", "client", "router"):
        raise ConfigError(f"zenoh mode must be peer, client or router; got {mode!r}")
    if security is not None:
        from common.security.hub import check_hubs
        from common.security.policy import check_endpoints

        check_endpoints([*listen, *connect], security)
        if probe:  # who serves the hub's address (TransportError: not up, retry)
            check_hubs(connect, security)
    conf = zenoh.Config()
    try:
        conf.insert_json5("mode", json.dumps(mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        # a silent peer is dropped after the lease (Zenoh's default is 10 s)
        conf.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
        conf.insert_json5("transport/link/tx/keep_alive", "4")
        # a connection that has not authenticated (TLS and Zenoh's open) within this
        # many ms is closed: idle unauthenticated connections do not pile up at a hub
        conf.insert_json5("transport/unicast/accept_timeout", str(ACCEPT_TIMEOUT_MS))
    except Exception as exc:
        raise ConfigError(
            f"invalid zenoh endpoint in {list(listen) + list(connect)}: {exc}"
        ) from None
    if security is not None and security.tls:
        tls = security.tls_config(bool(listen), bool(connect))
        conf.insert_json5("transport/link/tls", json.dumps(tls))
    if acl is not None:
        conf.insert_json5("access_control", json.dumps(acl))
    return conf


def open_with_retry(bus_cls, conf, timeout: float, who: str):
    """Open the session (``bus_cls(conf())``), retrying while the endpoint it connects
    to is not up yet (a client cannot open without it): an agent or a viewer may start
    before its hub. One line on stderr after 3 s of waiting."""
    import sys

    deadline = time.monotonic() + timeout
    said = False
    while True:
        try:
            return bus_cls(conf())
        except TransportError:
            if time.monotonic() >= deadline:
                raise
            if not said and time.monotonic() > deadline - timeout + 3.0:
                print(f"[{who}] waiting for the endpoint to come up ...", file=sys.stderr,
                      flush=True)  # fmt: skip
                said = True
            time.sleep(0.2)


class Bus:
    """What a node needs from the network. Callbacks run on the transport's threads."""

    def publisher(self, key: str, kind: str) -> Callable[[bytes], None]:
        """A ``put`` function for ``key``; ``kind`` is ``command``, ``state`` or
        ``state-latest`` (QoS, see the module doc)."""
        raise NotImplementedError

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> Callable[[], None]:
        """Deliver ``callback(key, payload)``; returns the function that undeclares it."""
        raise NotImplementedError

    def token(self, key: str) -> None:
        """Declare a liveliness token (presence) at ``key``."""
        raise NotImplementedError

    def watch(self, keyexpr: str, callback: Callable[[str, bool], None]) -> None:
        """``callback(key, alive)`` for the liveliness tokens matching ``keyexpr``,
        including those already present."""
        raise NotImplementedError

    def queryable(self, key: str, handler: Callable[[bytes | None], bytes | None]):
        """Answer queries on ``key`` with ``handler(query payload or None)`` (None: no
        reply); returns the function that undeclares it."""
        raise NotImplementedError

    def query(self, key: str, timeout: float = 2.0, payload: bytes | None = None) -> list[bytes]:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


_RUST_WHERE = re.compile(r"\s*(\bat /\S+\.rs:\d+\.?|\[|\])")


def zenoh_reason(exc: BaseException) -> str:
    """Zenoh's error without the Rust source paths it appends ("at /root/.cargo/…/tcp.rs:61")
    and without the brackets around its nested causes: what an operator can act on, e.g.
    "Can not create a new TCP listener bound to tcp/127.0.0.1:7447: 127.0.0.1:7447: Address
    already in use (os error 98)"."""
    text = _RUST_WHERE.sub(" ", str(exc))
    return " ".join(text.split()).rstrip(" .:") or type(exc).__name__


class ZenohBus(Bus):
    """A :class:`Bus` over one Zenoh session; declarations are made once and kept."""

    def __init__(self, config):
        import zenoh

        self._z = zenoh
        try:
            self.session = zenoh.open(config)
        except Exception as exc:
            raise TransportError(f"cannot open a zenoh session: {zenoh_reason(exc)}") from None
        self._keep: list = []
        self._closed = False
        # queryable handlers running, and when the last reply went out: close() lets
        # them finish and their replies leave (an agent that refuses a claim answers,
        # then exits at once)
        self._replies = threading.Condition()
        self._inflight = 0
        self._last_reply = -1e9

    def publisher(self, key, kind):
        z = self._z
        cc = z.CongestionControl.DROP if kind == "state-latest" else z.CongestionControl.BLOCK
        prio = z.Priority.INTERACTIVE_HIGH if kind == "command" else z.Priority.DATA_HIGH
        pub = self.session.declare_publisher(
            key,
            congestion_control=cc,
            priority=prio,
            express=True,
            reliability=z.Reliability.RELIABLE,
        )
        self._keep.append(pub)
        return pub.put

    def subscribe(self, key, callback):
        def on_sample(sample):
            callback(str(sample.key_expr), sample.payload.to_bytes())

        return self._declared(self.session.declare_subscriber(key, on_sample))

    def _declared(self, decl):
        """Keep ``decl`` until the bus closes; returns the function that undeclares it."""
        self._keep.append(decl)

        def undeclare() -> None:
            if decl in self._keep:
                self._keep.remove(decl)
                with contextlib.suppress(Exception):  # its session may be gone
                    decl.undeclare()

        return undeclare

    def token(self, key):
        self._keep.append(self.session.liveliness().declare_token(key))

    def watch(self, keyexpr, callback):
        put = self._z.SampleKind.PUT

        def on_sample(sample):
            callback(str(sample.key_expr), sample.kind == put)

        self._keep.append(
            self.session.liveliness().declare_subscriber(keyexpr, on_sample, history=True)
        )

    def queryable(self, key, handler):
        def on_query(query):
            with self._replies:
                self._inflight += 1
            try:
                payload = query.payload.to_bytes() if query.payload is not None else None
                reply = handler(payload)
                if reply is not None:
                    query.reply(key, reply)
            except Exception as exc:  # a failing handler must not kill zenoh's thread
                query.reply_err(str(exc).encode())
            finally:
                with self._replies:
                    self._inflight -= 1
                    self._last_reply = time.monotonic()
                    self._replies.notify_all()

        return self._declared(self.session.declare_queryable(key, on_query))

    def query(self, key, timeout=2.0, payload=None):
        out = []
        for reply in self.session.get(key, timeout=timeout, payload=payload):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
        return out

    def close(self):
        if self._closed:
            return
        self._closed = True
        with self._replies:  # the replies being written, then a moment for them to leave
            self._replies.wait_for(lambda: self._inflight == 0, timeout=1.0)
            linger = REPLY_LINGER - (time.monotonic() - self._last_reply)
        if linger > 0:
            time.sleep(linger)
        for d in reversed(self._keep):
            # a declaration may already be gone with its session: nothing left to release
            with contextlib.suppress(Exception):
                d.undeclare()
        self._keep.clear()
        self.session.close()


class MemoryNetwork:
    """A shared in-process 'network' for :class:`MemoryBus` instances (tests)."""

    def __init__(self):
        self.lock = threading.RLock()
        self.subs: list = []
        self.watchers: list = []
        self.tokens: dict = {}
        self.queryables: dict = {}


def _matches(keyexpr: str, key: str) -> bool:
    a, b = keyexpr.split("/"), key.split("/")
    return len(a) == len(b) and all(x in ("*", y) for x, y in zip(a, b, strict=True))


class MemoryBus(Bus):
    """Synchronous in-memory bus: ``publish`` calls matching subscribers directly."""

    def __init__(self, net: MemoryNetwork):
        self.net = net
        self.mine: list = []

    def publisher(self, key, kind):
        def put(payload: bytes):
            with self.net.lock:
                subs = [cb for k, cb in self.net.subs if _matches(k, key)]
            for cb in subs:
                cb(key, bytes(payload))

        return put

    def subscribe(self, key, callback):
        entry = (key, callback)
        with self.net.lock:
            self.net.subs.append(entry)

        def undeclare() -> None:
            with self.net.lock, contextlib.suppress(ValueError):
                self.net.subs.remove(entry)

        return undeclare

    def token(self, key):
        with self.net.lock:
            self.net.tokens[key] = self
            watchers = [cb for k, cb in self.net.watchers if _matches(k, key)]
        self.mine.append(key)
        for cb in watchers:
            cb(key, True)

    def watch(self, keyexpr, callback):
        with self.net.lock:
            self.net.watchers.append((keyexpr, callback))
            present = [k for k in self.net.tokens if _matches(keyexpr, k)]
        for k in present:
            callback(k, True)

    def queryable(self, key, handler):
        with self.net.lock:
            self.net.queryables[key] = handler

        def undeclare() -> None:
            with self.net.lock:
                if self.net.queryables.get(key) is handler:
                    del self.net.queryables[key]

        return undeclare

    def query(self, key, timeout=2.0, payload=None):
        with self.net.lock:
            hs = [h for k, h in self.net.queryables.items() if _matches(key, k)]
        replies = [h(payload) for h in hs]
        return [r for r in replies if r is not None]

    def close(self):
        for key in self.mine:
            with self.net.lock:
                self.net.tokens.pop(key, None)
                watchers = [cb for k, cb in self.net.watchers if _matches(k, key)]
            for cb in watchers:
                cb(key, False)
        self.mine.clear()
