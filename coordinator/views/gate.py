"""Who may open a live view: a front door for the web servers of ``view``, ``run --live``
and ``replay`` (Foxglove's WebSocket server, viser), which take any connection — so any
web page the operator has open could read the robots' states through the browser
(``new WebSocket("ws://127.0.0.1:8765")`` from ``http://evil.example``).

:class:`OriginGate` listens where the view was asked to, reads each connection's HTTP
request head and passes it to the server (on a loopback port of its own) only when

- its URL carries the view's token (``?token=…``, printed in the URL the command shows), or
- it comes from no web page (no ``Origin``: Foxglove's desktop app, scripts), or from the
  view's own page (``Origin`` the same as ``Host``), or from Foxglove's web app
  (``https://app.foxglove.dev``) — and its ``Host`` is a loopback name (a page of another
  origin cannot pass, nor one that rebinds its DNS name to 127.0.0.1).

Anything else gets ``403 Forbidden`` and is counted. Served beyond loopback, only the
token opens it.
"""

from __future__ import annotations

import contextlib
import secrets
import socket
import threading
from urllib.parse import parse_qs, urlsplit

from common.security.policy import is_loopback_host

__all__ = ["FOXGLOVE_APP", "OriginGate", "warn_if_exposed"]

FOXGLOVE_APP = "https://app.foxglove.dev"
HEAD_MAX = 16384  # bytes of a request head read before it is judged
HEAD_TIMEOUT_S = 5.0


def _split_host(value: str) -> str:
    """``host`` of ``host:port`` (``[v6]:port`` too)."""
    value = value.strip()
    if value.startswith("["):
        return value[1 : value.find("]")] if "]" in value else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


def _head(conn: socket.socket) -> bytes | None:
    conn.settimeout(HEAD_TIMEOUT_S)
    data = b""
    while b"\r\n\r\n" not in data:
        if len(data) > HEAD_MAX:
            return None
        chunk = conn.recv(4096)
        if not chunk:
            return None
        data += chunk
    conn.settimeout(None)
    return data


def _pump(src: socket.socket, dst: socket.socket) -> None:
    with contextlib.suppress(OSError):
        while chunk := src.recv(65536):
            dst.sendall(chunk)
    for s in (dst, src):
        with contextlib.suppress(OSError):
            s.shutdown(socket.SHUT_RDWR)


class OriginGate:
    """Listen on ``host:port`` (0: a free port, :attr:`port`) for the server on
    ``127.0.0.1:backend``; ``apps``: the web origins allowed besides the view's own."""

    def __init__(self, host: str, port: int, backend: int, apps=(FOXGLOVE_APP,)):
        self.host, self.backend, self.apps = host, int(backend), set(apps)
        self.token = secrets.token_urlsafe(16)
        self.refused = 0
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        family, kind, proto, _, addr = infos[0]
        self.sock = socket.socket(family, kind, proto)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind(addr)
            self.sock.listen(64)
        except OSError:
            self.sock.close()
            raise
        self.port = self.sock.getsockname()[1]
        self._closed = threading.Event()
        threading.Thread(target=self._accept, name="view-gate", daemon=True).start()

    def url(self, scheme: str, path: str = "/") -> str:
        """The URL to open, with the token (``scheme``: ``ws`` or ``http``)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{scheme}://{host}:{self.port}{path}?token={self.token}"

    def allows(self, head: bytes) -> bool:
        """Whether a request head may pass (see the module's docstring)."""
        try:
            lines = head.decode("latin-1").split("\r\n")
            target = lines[0].split(" ")[1]
        except IndexError:
            return False
        headers = {}
        for line in lines[1:]:
            name, sep, value = line.partition(":")
            if sep:
                headers[name.strip().lower()] = value.strip()
        token = parse_qs(urlsplit(target).query).get("token", [""])[0]
        if token and secrets.compare_digest(token, self.token):
            return True
        host = headers.get("host", "")
        if not host or not is_loopback_host(_split_host(host)):
            return False  # beyond loopback (or a rebound name): the token only
        origin = headers.get("origin")
        if origin is None:
            return True  # not a web page's request
        return origin in self.apps or urlsplit(origin).netloc.lower() == host.lower()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        try:
            head = _head(conn)
        except OSError:
            head = None
        if head is None or not self.allows(head):
            self.refused += 1
            with contextlib.suppress(OSError):
                conn.sendall(b"HTTP/1.1 403 Forbidden\r\nContent-Length: 0\r\n"
                             b"Connection: close\r\n\r\n")  # fmt: skip
            conn.close()
            return
        try:
            up = socket.create_connection(("127.0.0.1", self.backend), timeout=5.0)
            up.settimeout(None)
            up.sendall(head)
        except OSError:
            conn.close()
            return
        threading.Thread(target=_pump, args=(up, conn), daemon=True).start()
        _pump(conn, up)

    def close(self) -> None:
        self._closed.set()
        with contextlib.suppress(OSError):
            self.sock.close()


def warn_if_exposed(host: str, say) -> None:
    """One line when a view listens beyond loopback: only its token keeps others out."""
    if not is_loopback_host(host):
        say(
            f"warning: serving on {host}, beyond this machine: anyone who reaches it and has "
            "the URL's token can watch the robots (keep the URL private, or serve on 127.0.0.1)"
        )
