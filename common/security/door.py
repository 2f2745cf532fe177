"""The router's door: at most ``cap`` sessions per identity, so that one certificate of
the CA — a viewer's — cannot open sessions until the router takes no more, and the
pair's own identities always find room.

Zenoh counts sessions globally (``transport/unicast/max_sessions``) and its access control
judges messages, not connections. But the router runs in this process, and Zenoh says
which name each link authenticated (``SessionInfo.declare_link_events_listener``:
``Link.auth_identifier``, its two locators). :class:`SessionCap` counts the open links
of each identity; a link beyond its identity's cap is cut at once — the process's own
socket of that connection (found in ``/proc/self/fd`` by its peer's address) is shut
down, so Zenoh sees the link go and drops its session — counted, and said once per
identity. Nothing stands in the data path.
"""

from __future__ import annotations

import contextlib
import os
import socket
import stat
import threading
from collections import Counter

__all__ = ["SESSIONS_PER_IDENTITY", "SessionCap", "cut"]

SESSIONS_PER_IDENTITY = 16
"""Sessions one identity may hold at the router (an agent or a coordinator holds one)."""


def _address(locator: str) -> tuple[str, int] | None:
    """``(host, port)`` of a locator ``proto/host:port`` (None: not an address)."""
    from common.security.policy import endpoint_address

    try:
        return endpoint_address(locator)
    except ValueError:
        return None


def cut(peers) -> int:
    """Shut down this process's sockets connected to any of ``peers`` (``(host, port)``
    pairs); returns how many. The socket itself is shut down (its owner — Zenoh — sees
    the connection end); only the duplicate made to reach it is closed."""
    want = {(h, p) for h, p in peers}
    done = 0
    for name in os.listdir("/proc/self/fd"):
        with contextlib.suppress(OSError, ValueError):
            fd = int(name)
            if not stat.S_ISSOCK(os.fstat(fd).st_mode):
                continue
            s = socket.socket(fileno=os.dup(fd))
            try:
                peer = s.getpeername()
                if (peer[0], peer[1]) in want:
                    s.shutdown(socket.SHUT_RDWR)
                    done += 1
            finally:
                s.close()
    return done


class SessionCap:
    """Count the router's links by identity and cut those beyond ``cap``.

    Args:
        cap: sessions per identity (:data:`SESSIONS_PER_IDENTITY`).
        log: ``log(line)`` for the first refusal of each identity.
    """

    def __init__(self, cap: int = SESSIONS_PER_IDENTITY, log=None):
        self.cap = int(cap)
        self.log = log or (lambda line: None)
        self.lock = threading.Lock()
        self.links: dict = {}  # (src, dst) -> identity, of the links open now
        self.open: Counter = Counter()  # identity -> links open
        self.refused: Counter = Counter()  # identity -> links cut beyond the cap
        self._listener = None

    def watch(self, session) -> None:
        """Watch ``session``'s links (the router's Zenoh session)."""
        self._listener = session.info.declare_link_events_listener(self.on_link, history=True)

    def on_link(self, event) -> None:
        link = event.link
        key = (str(link.src), str(link.dst))
        if not str(event.kind).endswith("PUT"):
            with self.lock:
                who = self.links.pop(key, None)
                if who is not None:
                    self.open[who] -= 1
            return
        who = link.auth_identifier
        if not who:
            return  # no certificate on this link (a plain tcp listener): nothing to count
        with self.lock:
            if key in self.links:
                return
            self.links[key] = who
            self.open[who] += 1
            over = self.open[who] > self.cap
            if over:
                self.refused[who] += 1
            first = self.refused[who] == 1
        if over:
            cut([a for a in (_address(link.src), _address(link.dst)) if a is not None])
            if first:
                self.log(f"refusing sessions of {who!r} beyond {self.cap} (--sessions-per-"
                         "identity): the pair's own identities keep their room")  # fmt: skip
