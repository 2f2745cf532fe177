"""Message authentication on the bus: every payload travels in an envelope with the
pair's session epoch and a per-key sequence number, authenticated with HMAC-SHA256
over the key expression, the epoch, the sequence number and the body under the pair's
secret (the idea of MAVLink 2 message signing).

A receiver drops — and counts — a payload that is not an envelope, whose tag does not
verify, whose epoch is not the one it accepts, or whose sequence number on its key is
not newer than the last one accepted in that epoch (a replay). Without a secret the
envelope carries epoch and sequence number unsigned: the session logic still holds,
but nothing is protected against a participant that reaches the bus.

:class:`SecureBus` wraps a :class:`~common.net.transport.Bus` so that the agents and the
coordinator publish, subscribe, query and answer through envelopes transparently.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import struct
import threading
from collections import OrderedDict

__all__ = ["AuthError", "Envelope", "Scope", "SecureBus", "new_epoch", "new_secret", "peek"]

_SIGNED, _PLAIN = b"R1", b"R0"
_HEAD = struct.Struct(">2sQQ")  # magic, epoch, sequence number
_TAG = 32
SECRET_BYTES = 32
MAX_PAYLOAD = 1 << 20
"""The largest envelope a receiver looks at (bytes); a bigger one is refused unread."""
EPOCHS_KEPT = 1024
"""Epochs whose newest sequence number a key remembers (the newest epochs): a message of
any of them replayed is refused, whatever came in between."""


class AuthError(ValueError):
    """A payload that must not be acted on (the reason is the message)."""


def new_epoch() -> int:
    """A fresh, random, non-zero session epoch."""
    return secrets.randbits(63) | 1


def new_secret() -> bytes:
    return secrets.token_bytes(SECRET_BYTES)


class Envelope:
    """Seal and open payloads with the pair's ``secret`` (None: unsigned). ``verify =
    False``: an observer's envelope, which opens signed and unsigned payloads alike
    without checking them (:func:`peek`; ``rendezvous view`` without the pair's key)."""

    def __init__(self, secret: bytes | None, verify: bool = True):
        if secret is not None and len(secret) < 16:
            raise ValueError("the pair secret must be at least 16 bytes")
        self.secret, self.verify = secret, verify

    def _tag(self, key: str, head: bytes, body: bytes) -> bytes:
        m = hmac.new(self.secret, key.encode(), hashlib.sha256)
        m.update(head)
        m.update(body)
        return m.digest()

    def seal(self, key: str, epoch: int, seq: int, body: bytes) -> bytes:
        if self.secret is None:
            return _HEAD.pack(_PLAIN, epoch, seq) + body
        head = _HEAD.pack(_SIGNED, epoch, seq)
        return head + body + self._tag(key, head, body)

    def open(self, key: str, payload: bytes) -> tuple[int, int, bytes]:
        """``(epoch, seq, body)`` of an envelope on ``key``; raises :class:`AuthError`."""
        if not self.verify:
            return peek(payload)
        payload = bytes(payload)
        if len(payload) < _HEAD.size:
            raise AuthError("not an envelope")
        magic, epoch, seq = _HEAD.unpack_from(payload)
        if self.secret is None:
            if magic != _PLAIN:
                raise AuthError("signed envelope, no key to check it" if magic == _SIGNED
                                else "not an envelope")  # fmt: skip
            return epoch, seq, payload[_HEAD.size :]
        if magic != _SIGNED or len(payload) < _HEAD.size + _TAG:
            raise AuthError("unsigned" if magic == _PLAIN else "not an envelope")
        body, tag = payload[_HEAD.size : -_TAG], payload[-_TAG:]
        if not hmac.compare_digest(tag, self._tag(key, payload[: _HEAD.size], body)):
            raise AuthError("bad signature")
        return epoch, seq, body


def peek(payload: bytes) -> tuple[int, int, bytes]:
    """``(epoch, seq, body)`` of an envelope, signed or not, *without* checking its
    signature: for an observer that holds no key and acts on nothing (``rendezvous
    view``); raises :class:`AuthError` when it is not an envelope."""
    payload = bytes(payload)
    if len(payload) < _HEAD.size:
        raise AuthError("not an envelope")
    magic, epoch, seq = _HEAD.unpack_from(payload)
    if magic == _PLAIN:
        return epoch, seq, payload[_HEAD.size :]
    if magic == _SIGNED and len(payload) >= _HEAD.size + _TAG:
        return epoch, seq, payload[_HEAD.size : -_TAG]
    raise AuthError("not an envelope")


class SecureBus:
    """A bus whose every payload is an :class:`Envelope` of the current epoch.

    ``epoch`` is what this process seals with and accepts (the coordinator's claim;
    for an agent, the epoch it joined, 0 before). Subscribers and queryables see only
    authentic bodies of the accepted epoch (``any_epoch=True``: any epoch, for the
    join handshake), newer on their key than the last one accepted; everything else is
    counted in :attr:`rejected` by reason and dropped. ``verify = False``: an observer
    that holds no key (see :class:`Envelope`); the freshness rule still holds.
    """

    def __init__(self, bus, secret: bytes | None, epoch: int = 0, verify: bool = True):
        self.bus = bus
        self.env = Envelope(secret, verify)
        self.epoch = epoch
        self._lock = threading.Lock()
        self._seq: dict = {}  # key -> last sequence number sent
        self._seen: dict = {}  # window -> OrderedDict(epoch -> last seq accepted), newest last
        self._subscriptions = 0
        self.rejected: dict = {}

    @property
    def signed(self) -> bool:
        return self.env.secret is not None

    def set_epoch(self, epoch: int) -> None:
        """A new session: seal with ``epoch``, accept only it."""
        with self._lock:
            self.epoch = epoch

    def _reject(self, reason: str) -> None:
        with self._lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def seal(self, key: str, body: bytes, epoch: int | None = None) -> bytes:
        with self._lock:
            seq = self._seq.get(key, 0) + 1
            self._seq[key] = seq
            ep = self.epoch if epoch is None else epoch
        return self.env.seal(key, ep, seq, body)

    def open(self, key: str, payload: bytes, any_epoch: bool = False, quiet: bool = False,
             window: str | None = None):  # fmt: skip
        """``(epoch, body)``, or None (counted) when it must not be acted on; with
        ``quiet`` a message of another epoch is dropped uncounted (another session's
        heartbeat is traffic, not an attack).

        The cheap refusals come first, on the clear header alone — an oversized
        payload, another epoch, a sequence number not newer on its key (a replay) — so
        a flood of those costs no signature check; only a message that passes them is
        authenticated, and only an authentic one moves the replay window (``window``: whose
        — each subscription keeps its own, so two on one key both hear each message)."""
        window = key if window is None else window
        payload = bytes(payload)
        if len(payload) > MAX_PAYLOAD:
            self._reject("oversized")
            return None
        try:
            epoch, seq, _ = peek(payload)
        except AuthError as exc:
            self._reject(str(exc))
            return None
        if not self._fresh(window, epoch, seq, any_epoch, quiet, admit=False):
            return None
        try:
            epoch, seq, body = self.env.open(key, payload)
        except AuthError as exc:
            self._reject(str(exc))
            return None
        # again, now that it is authentic, and taken into the window in the same breath
        # (a twin may have been admitted, or the epoch changed, since the header check)
        if not self._fresh(window, epoch, seq, any_epoch, quiet, admit=True):
            return None
        return epoch, body

    def _fresh(self, key, epoch, seq, any_epoch, quiet, admit: bool) -> bool:
        """Whether a message of ``epoch`` and ``seq`` on ``key`` is of the accepted
        epoch and newer than the last one admitted on its key (else counted, but for a
        ``quiet`` other epoch); with ``admit`` it becomes the last one admitted."""
        with self._lock:
            if not any_epoch and epoch != self.epoch:
                reason = None if quiet else "wrong epoch"
            else:
                seen = self._seen.get(key)
                last = None if seen is None else seen.get(epoch)
                if last is not None and seq <= last:
                    reason = "replayed"
                else:
                    if admit:  # remembered across epochs: another one's does not reset it
                        if seen is None:
                            seen = self._seen[key] = OrderedDict()
                        seen[epoch] = seq
                        seen.move_to_end(epoch)
                        if len(seen) > EPOCHS_KEPT:
                            seen.popitem(last=False)
                    return True
            if reason is not None:
                self.rejected[reason] = self.rejected.get(reason, 0) + 1
        return False

    # -------------------------------------------------------------- the Bus API
    def publisher(self, key: str, kind: str):
        put = self.bus.publisher(key, kind)
        return lambda body: put(self.seal(key, body))

    def subscribe(self, key: str, callback, any_epoch: bool = False, quiet: bool = False):
        """``callback(key, body)`` for every authentic, fresh message on ``key``
        (``quiet``: see :meth:`open`)."""

        with self._lock:
            self._subscriptions += 1
            window = f"{key}\0{self._subscriptions}"

        def cb(k, payload):
            opened = self.open(k, payload, any_epoch, quiet, window)
            if opened is not None:
                callback(k, opened[1])

        return self.bus.subscribe(key, cb)

    def queryable(self, key: str, handler, any_epoch: bool = False) -> None:
        """``handler(body or None, epoch) -> reply body`` (or None: no reply); the
        reply is sealed with the query's epoch."""

        def on_query(payload):
            epoch, body = self.epoch, None
            if payload:
                opened = self.open(key, payload, any_epoch)
                if opened is None:
                    return None
                epoch, body = opened
            elif self.signed:  # a query that proves nothing gets nothing
                self._reject("unsigned query")
                return None
            reply = handler(body, epoch)
            return None if reply is None else self.seal(key + "#reply", reply, epoch)

        return self.bus.queryable(key, on_query)

    def query(self, key: str, body: bytes | None = None, timeout: float = 2.0) -> list:
        """The authentic reply bodies of the current epoch."""
        payload = None if body is None else self.seal(key, body)
        out = []
        for reply in self.bus.query(key, timeout=timeout, payload=payload):
            opened = self.open(key + "#reply", reply)
            if opened is not None:
                out.append(opened[1])
        return out

    def scope(self) -> Scope:
        """This bus for one session's declarations, undeclared together by
        :meth:`Scope.close` (a policy's subscriptions end with its session)."""
        return Scope(self)

    def token(self, key: str) -> None:
        self.bus.token(key)

    def watch(self, keyexpr: str, callback) -> None:
        self.bus.watch(keyexpr, callback)

    def close(self) -> None:
        self.bus.close()


class Scope:
    """A :class:`SecureBus` whose subscriptions and queryables end together
    (:meth:`close`): one session's policy, whose successor must not share its key with
    a stale listener (an old queryable answering with an old plan)."""

    def __init__(self, bus: SecureBus):
        self._bus = bus
        self._undeclare: list = []

    def __getattr__(self, name):
        return getattr(self._bus, name)

    def subscribe(self, key: str, callback, any_epoch: bool = False, quiet: bool = False):
        undo = self._bus.subscribe(key, callback, any_epoch, quiet)
        self._undeclare.append(undo)
        return undo

    def queryable(self, key: str, handler, any_epoch: bool = False):
        undo = self._bus.queryable(key, handler, any_epoch)
        self._undeclare.append(undo)
        return undo

    def close(self) -> None:
        for undo in reversed(self._undeclare):
            if undo is not None:
                undo()
        self._undeclare.clear()
