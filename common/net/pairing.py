"""The autonomous pair's handshake: two agents and no coordinator agree on a session
peer to peer (thesis 7.2: "two entirely autonomous and independent entities").

The base answers, the arm asks — a fixed order, so two agents never open two sessions
at once. It is the coordinator's claim (:mod:`common.net.session`) with the epoch no
longer chosen by one side but derived from a fresh nonce of *each* side and the digest
of the run both mean to run:

1. the arm asks the base's ``join`` queryable for a challenge; the base answers with
   its stateless nonce ``N_b`` (its boot key's tag: it keeps no table a flood could
   fill) and its wall clock;
2. the arm draws its own nonce ``N_a`` and claims with ``N_a``, ``N_b``, its run's
   description, where its arm stands, and (wall clock) the start time it proposes —
   sealed under the pair secret with epoch ``E = pair_epoch(N_a, N_b, digest)``;
3. the base checks that ``N_b`` is its own and fresh, that the description equals its
   own, and that the claim's envelope carries exactly ``E``; its answer — where the base
   stands — is sealed with ``E``.

Each side thereby proves it holds the pair secret over a value the other has just made
up: a recorded handshake replayed into fresh agents answers no nonce they issued, and
every message of an old session carries an epoch neither accepts any more. An identity
without the pair secret (the viewer's certificate) can seal nothing. Once bound, each
agent hears only signed messages of ``E``.
"""

from __future__ import annotations

import hashlib
import secrets
import struct

import msgpack

from common.net.messages import now_ns
from common.net.session import SessionGate, challenge_request
from common.security.auth import new_epoch

__all__ = ["PairGate", "PairingRefusedError", "description_digest", "pair_epoch", "pair_with"]

NONCE_BYTES = 32
START_DELAY = 1.0
"""Seconds between the claim and the wall clock's agreed start (the base's reply and both
set-ups must fit in it; a start already past is refused by the base)."""


class PairingRefusedError(ValueError):
    """The peer refused the claim for good (another run, a pair held): the reason."""


def description_digest(description: dict) -> bytes:
    """SHA-256 of a run's description in a canonical form (sorted keys)."""
    body = msgpack.packb(sorted(description.items()), use_bin_type=True)
    return hashlib.sha256(b"rendezvous-pair-run\0" + body).digest()


def pair_epoch(arm_nonce: bytes, base_nonce: bytes, digest: bytes) -> int:
    """The session epoch both sides derive: non-zero, 63 bits, fresh as either nonce."""
    h = hashlib.sha256(b"rendezvous-pair-epoch\0" + arm_nonce + base_nonce + digest).digest()
    return (struct.unpack(">Q", h[:8])[0] >> 1) | 1


class PairGate(SessionGate):
    """The base's side: :class:`~common.net.session.SessionGate` whose claim must be
    sealed with the epoch derived from both nonces and the base's own run, say where
    the arm stands and, under the wall clock, propose a start still ahead; the answer
    says where the base stands (``pose()``)."""

    sides = ("the arm", "the base")

    def __init__(self, pair: str, description: dict, pose, setup_s=lambda: 0.0, **kw):
        super().__init__(pair, "base", description, **kw)
        self.digest = description_digest(description)
        self.pose, self.setup_s = pose, setup_s
        self.ready = False  # challenges are answered once the base's session is set up
        self.claim: dict | None = None  # the bound claim: its "arm" and "start_ns"

    def _challenge(self, epoch: int) -> bytes:
        """The challenge, with where the base stands and how long its set-up takes (the
        arm proposes the wall clock's start from them); none before it is ready."""
        if not self.ready:
            return msgpack.packb({"ok": False, "reason": "not ready", "code": "challenge"},
                                 use_bin_type=True)  # fmt: skip
        reply = msgpack.unpackb(super()._challenge(epoch), raw=False)
        reply.update(base=[float(x) for x in self.pose()], setup_s=float(self.setup_s()))
        return msgpack.packb(reply, use_bin_type=True)

    def _tag(self, epoch: int, issued: bytes) -> bytes:
        """A challenge is asked under an epoch of the arm's attempt and answered in the
        epoch it helps derive: bound to this process's boot key and issue time alone."""
        return super()._tag(0, issued)

    def _refusal(self, epoch: int, nonce: bytes, alive: set, msg: dict):
        mine = msg.get("mine")
        if not isinstance(mine, bytes) or len(mine) != NONCE_BYTES:
            return "the claim carries no nonce of the arm's", "malformed"
        arm = msg.get("arm")
        if not (isinstance(arm, list) and arm and all(isinstance(x, float) for x in arm)):
            return "the claim does not say where the arm stands", "malformed"
        start = msg.get("start_ns")
        if start is not None and (not isinstance(start, int) or start < now_ns()):
            return "the proposed start has passed: claim again", "challenge"
        refusal = super()._refusal(epoch, nonce, alive, msg)
        if refusal is not None:
            return refusal
        if epoch != pair_epoch(mine, nonce, self.digest) and msg["run"] == self.description:
            # the same run, but an epoch not made of this challenge and the arm's nonce
            return "the claim's epoch is not the one both nonces give", "challenge"
        return None  # (another run's digest gives another epoch: said as the mismatch)

    def _joined(self, msg: dict) -> bytes:
        self.claim = {"arm": msg["arm"], "start_ns": msg.get("start_ns")}
        pose = [float(x) for x in self.pose()]
        return msgpack.packb({"ok": True, "reason": "", "code": "", "base": pose},
                             use_bin_type=True)  # fmt: skip


def _unpack(reply: bytes) -> dict:
    try:
        out = msgpack.unpackb(reply, raw=False)
    except (ValueError, TypeError, msgpack.UnpackException):
        return {}
    return out if isinstance(out, dict) else {}


def pair_with(bus, keys, description: dict, arm_q, start_delay=None):
    """The arm's side: one attempt at the handshake with the base.

    Args:
        bus: the arm's :class:`~common.security.auth.SecureBus` (its epoch is set to the
            session's on success, and back to 0 otherwise).
        description: the arm's run (:func:`~common.net.session.describe`).
        arm_q: where the arm stands (its joints), for the pair's re-plan on a resume.
        start_delay: wall clock: ``start_delay(base pose, base's set-up s)`` -> seconds
            from now to the start proposed (None, or a None result: lockstep).

    Returns:
        ``(epoch, reply, clock)`` on success: the base's answer (``base``: its pose) and
        ``(offset s, round trip s)`` of the base's wall clock against this one; None when
        the base did not answer or asked for a new challenge.

    Raises:
        PairingRefusedError: the base runs another run (a base still in a session with
            another arm says "held": None, asked again).
    """
    # the challenge asked under an epoch of its own: a restarted arm's first request is
    # not the replay of its predecessor's (the base's window is kept per epoch)
    bus.set_epoch(new_epoch())
    nonce, clock, challenge = None, None, {}
    t0 = now_ns()
    for reply in bus.query(keys.join("base"), challenge_request(), timeout=1.0):
        t1 = now_ns()
        answer = _unpack(reply)
        if isinstance(answer.get("nonce"), bytes):
            nonce, challenge = answer["nonce"], answer
            if isinstance(answer.get("now_ns"), int):
                clock = ((answer["now_ns"] - (t0 + t1) / 2) * 1e-9, (t1 - t0) * 1e-9)
    if nonce is None:
        bus.set_epoch(0)
        return None
    delay = None
    if start_delay is not None:
        base, setup_s = challenge.get("base"), challenge.get("setup_s")
        if not (isinstance(base, list) and len(base) == 3 and isinstance(setup_s, float)):
            bus.set_epoch(0)
            return None  # not a challenge of an autonomous base
        delay = start_delay(base, setup_s)
    mine = secrets.token_bytes(NONCE_BYTES)
    epoch = pair_epoch(mine, nonce, description_digest(description))
    claim = {
        "run": description,
        "nonce": nonce,
        "mine": mine,
        "arm": [float(x) for x in arm_q],
        "start_ns": None if delay is None else now_ns() + round(delay * 1e9),
    }
    bus.set_epoch(epoch)  # the claim is sealed with the epoch, and so is the answer
    for reply in bus.query(keys.join("base"), msgpack.packb(claim, use_bin_type=True), 1.0):
        answer = _unpack(reply)
        if answer.get("ok"):
            return epoch, {**answer, "start_ns": claim["start_ns"]}, clock
        if (answer.get("code") or "") == "mismatch":  # "held", "ended", "challenge": again
            bus.set_epoch(0)
            raise PairingRefusedError(str(answer.get("reason", "refused")))
    bus.set_epoch(0)
    return None
