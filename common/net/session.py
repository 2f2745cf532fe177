"""The session handshake: a coordinator claims a pair with a fresh epoch and the
description of its run; each agent compares it with its own and joins, or refuses —
another coordinator holds the pair, or the two ends would not run the same scenario
(the first differing key is named).

A claim is the answer to the agent's challenge (Noise's and TLS's idea of a fresh
handshake): the coordinator first asks for a nonce, then claims with the nonce inside
its signed envelope (which covers the epoch, the run's description and the nonce), so a
recorded claim is worth nothing — its nonce was used, or never issued by this agent.
An agent never rejoins a session it has left, and it counts a pair as held only while
its coordinator's signed heartbeat is fresh: a liveliness token alone proves nothing.
The agent's side is :class:`SessionGate`, pure logic the agent runs under its lock.

The agent keeps no table of the challenges it issued (a table a flood could fill and
evict the real coordinator's challenge from): a challenge is ``issued-at ‖ HMAC(the
agent's boot key, epoch ‖ issued-at)`` — the agent recognises its own, for that epoch,
within :data:`CHALLENGE_TTL`, and never one issued before it restarted. Each epoch is
claimed at most once. A refused claim says why in a ``code`` — ``challenge`` (ask again),
``held``, ``ended``, ``mismatch``, ``malformed`` — and :func:`claim` asks for a new
challenge where the code says so instead of failing.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import struct
import time
from collections import OrderedDict

import msgpack

from common.core.errors import ConfigError
from common.net.messages import now_ns

__all__ = [
    "CHALLENGE_TTL",
    "HELD_FOR",
    "PairClaimedError",
    "ScenarioMismatchError",
    "SessionGate",
    "challenge_request",
    "claim",
    "claim_request",
    "describe",
    "first_difference",
    "join_reply",
    "skew_refusal",
]

CHALLENGE_TTL = 30.0
"""Seconds an agent's challenge stays answerable."""
HELD_FOR = 3.0
"""Seconds without a signed word from the bound coordinator after which the pair is free
(its heartbeat comes every :data:`HEARTBEAT` s)."""
HEARTBEAT = 0.25
NONCE_BYTES = 32  # 8 bytes of the issue time (µs), 24 of the tag
_ENDED = 4096  # ended (or claimed) sessions remembered (the newest)
_ISSUED = struct.Struct(">Q")
CLOCK_OFFSET_MAX = 0.1
"""Seconds an agent's wall clock may be off the coordinator's under the wall clock."""


class PairClaimedError(ConfigError):
    """Another live coordinator holds the pair."""


class ScenarioMismatchError(ConfigError):
    """The two ends of a pair would not run the same thing."""


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and k != "mount":
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def describe(scenario: dict, clock: str, **run) -> dict:
    """Everything that shapes the run, flat: every key of the scenario's table (but its
    name and description), the clock, and ``run`` (base model, and in the decentralized
    mode the scheme, variant, law and planner the robot runs)."""
    d = {k: v for k, v in _flatten(scenario).items() if k not in ("name", "description")}
    d["run.clock"] = clock
    d.update({f"run.{k}": v for k, v in run.items() if v is not None})
    return d


def first_difference(mine: dict, theirs: dict, sides=("the coordinator", "the agent")):
    """The first of ``mine``'s keys whose value ``theirs`` does not share, as a line
    (``sides``: who holds ``theirs`` and who ``mine``), or None."""
    for key, value in mine.items():
        other = theirs.get(key, "<missing>")
        if other != value:
            return f"{key} = {other!r} at {sides[0]}, {value!r} at {sides[1]}"
    return None


def join_reply(ok: bool, reason: str = "", code: str = "") -> bytes:
    return msgpack.packb({"ok": ok, "reason": reason, "code": code}, use_bin_type=True)


def challenge_request() -> bytes:
    """The coordinator's first step: ask the agent for a nonce."""
    return msgpack.packb({"challenge": True}, use_bin_type=True)


def claim_request(run: dict, nonce: bytes) -> bytes:
    """The coordinator's second step: the claim, with the agent's nonce."""
    return msgpack.packb({"run": run, "nonce": bytes(nonce)}, use_bin_type=True)


def _remember(epochs: OrderedDict, epoch: int) -> None:
    """``epoch`` into a memory of the newest :data:`_ENDED` epochs."""
    epochs[epoch] = None
    while len(epochs) > _ENDED:
        epochs.popitem(last=False)


class SessionGate:
    """An agent's side of the claim: which session it is bound to, the challenges it
    issued, the sessions it has left, and when it last heard its coordinator.

    Args:
        pair: the agent's pair; role: ``arm`` or ``base``.
        description: the agent's own run (:func:`describe`).
        clock: monotonic seconds (a test's clock).
    """

    def __init__(self, pair: str, role: str, description: dict, clock=time.monotonic):
        self.pair, self.role, self.description, self.clock = pair, role, description, clock
        self.bound: int | None = None
        self._boot = secrets.token_bytes(32)  # the key of this process's challenges
        self.claimed: OrderedDict = OrderedDict()  # epochs claimed (once each), newest last
        self.ended: OrderedDict = OrderedDict()  # epoch -> None
        self.last_heard = -float("inf")
        self.refused = 0

    def answer(self, body: bytes | None, epoch: int, alive: set) -> tuple[bytes, str | None, str]:
        """The reply to a ``join`` query of ``epoch``, what it did — ``"bound"``,
        ``"mismatch"`` (the run differs: the agent stops) or None — and, for a mismatch,
        the first differing key as a line.

        Args:
            body: the query's body (a challenge request or a claim).
            epoch: the query's epoch (authenticated by its envelope).
            alive: the epochs whose coordinator liveliness token is up.
        """
        try:
            msg = msgpack.unpackb(body, raw=False) if body else None
            if not isinstance(msg, dict):
                raise ValueError
        except (ValueError, TypeError, msgpack.UnpackException):
            return join_reply(False, "malformed claim", "malformed"), None, ""
        if msg.get("challenge") is True:
            return self._challenge(epoch), None, ""
        run, nonce = msg.get("run"), msg.get("nonce")
        if not isinstance(run, dict) or not isinstance(nonce, bytes):
            return join_reply(False, "malformed claim", "malformed"), None, ""
        if self.bound == epoch:  # the same claim again (a lost reply): joined already
            return self._joined(msg), None, ""
        refusal = self._refusal(epoch, nonce, alive, msg)
        if refusal is not None:
            self.refused += 1
            return join_reply(False, *refusal), None, ""
        diff = first_difference(self.description, run, self.sides)
        if diff is not None:
            why = f"the {self.role} agent runs another scenario: {diff}"
            return join_reply(False, why, "mismatch"), "mismatch", diff
        self.bound, self.last_heard = epoch, self.clock()
        return self._joined(msg), "bound", ""

    sides = ("the coordinator", "the agent")
    """Who the claim's description and the agent's own are, in a mismatch's line."""

    def _joined(self, msg: dict) -> bytes:
        """The reply to a claim that bound this agent."""
        return join_reply(True)

    def _tag(self, epoch: int, issued: bytes) -> bytes:
        m = hmac.new(self._boot, _ISSUED.pack(epoch & (2**64 - 1)) + issued, hashlib.sha256)
        return m.digest()[: NONCE_BYTES - _ISSUED.size]

    def _challenge(self, epoch: int) -> bytes:
        """A challenge for ``epoch``: nothing is stored, so no flood of requests can push
        out the real coordinator's."""
        issued = _ISSUED.pack(int(self.clock() * 1e6) & (2**64 - 1))
        nonce = issued + self._tag(epoch, issued)
        return msgpack.packb({"ok": True, "nonce": nonce, "now_ns": now_ns()}, use_bin_type=True)

    def _refusal(self, epoch: int, nonce: bytes, alive: set, msg: dict) -> tuple[str, str] | None:
        """``(reason, code)`` of a claim refused (``msg``: the claim), or None."""
        if epoch in self.ended:
            return f"session {epoch:016x} has ended: a new claim is a new session", "ended"
        issued, tag = nonce[: _ISSUED.size], nonce[_ISSUED.size :]
        if len(nonce) != NONCE_BYTES or not hmac.compare_digest(tag, self._tag(epoch, issued)):
            return (
                "the claim answers no challenge this agent issued for its epoch (one issued "
                "before it restarted, or forged): ask for a new challenge",
                "challenge",
            )
        if self.clock() - _ISSUED.unpack(issued)[0] * 1e-6 > CHALLENGE_TTL:
            return "the challenge expired: ask for a new one", "challenge"
        if epoch in self.claimed:  # every epoch claims once, with whatever challenge
            return (
                f"session {epoch:016x} was claimed already: a new claim is a new session",
                "ended",
            )
        if self.held(alive):
            return f"pair {self.pair!r} is held by another coordinator", "held"
        _remember(self.claimed, epoch)
        return None

    def held(self, alive: set) -> bool:
        """Another coordinator holds the pair: bound, its token up, and heard lately."""
        return (
            self.bound is not None
            and self.bound in alive
            and self.clock() - self.last_heard < HELD_FOR
        )

    def heard(self, epoch: int) -> None:
        """An authentic message of ``epoch`` arrived (a heartbeat, a command)."""
        if epoch == self.bound:
            self.last_heard = self.clock()

    def end(self, epoch: int | None = None) -> None:
        """The session ``epoch`` (the bound one by default) is over, for good."""
        epoch = self.bound if epoch is None else epoch
        if epoch is None:
            return
        _remember(self.ended, epoch)
        if self.bound == epoch:
            self.bound = None


def _answer(reply: bytes) -> dict | None:
    try:
        answer = msgpack.unpackb(reply, raw=False)
        return answer if isinstance(answer, dict) else None
    except (ValueError, TypeError, msgpack.UnpackException):
        return None  # not an answer (an unsigned deployment's noise)


def claim(bus, keys, roles, describe, deadline: float, clocks: dict | None = None) -> list:
    """The coordinator's half: claim every agent of ``roles`` for the bus's epoch, each
    with the answer to its challenge and the description of its run.

    Args:
        bus: the coordinator's :class:`~common.security.auth.SecureBus`.
        keys: the pair's :class:`~common.core.keys.Keys`.
        roles: the agents to claim; describe: ``describe(role) -> dict``.
        deadline: ``time.monotonic()`` after which the unanswered are given up.
        clocks: filled with ``role -> (offset s, round trip s)``: how far the agent's
            wall clock is ahead of this one, measured on the challenge's round trip
            (the agent's time against the midpoint of the query).

    Returns:
        The roles that did not answer by the deadline (empty: all joined).

    Raises:
        PairClaimedError: an agent is held by another live coordinator.
        ScenarioMismatchError: an agent runs another scenario (the key is named).
    """
    joined: set = set()
    while True:
        for role in (r for r in roles if r not in joined):
            nonce = None
            t0 = now_ns()
            for reply in bus.query(keys.join(role), challenge_request(), timeout=1.0):
                t1 = now_ns()
                answer = _answer(reply) or {}
                got, theirs = answer.get("nonce"), answer.get("now_ns")
                nonce = got if isinstance(got, bytes) else nonce
                if clocks is not None and isinstance(theirs, int):
                    clocks[role] = ((theirs - (t0 + t1) / 2) * 1e-9, (t1 - t0) * 1e-9)
            if nonce is None:
                continue
            for reply in bus.query(
                keys.join(role), claim_request(describe(role), nonce), timeout=1.0
            ):
                answer = _answer(reply)
                if answer is None:
                    continue
                code = answer.get("code") or ""
                if answer.get("ok"):
                    joined.add(role)
                elif code == "challenge":  # its challenge is gone (it restarted): again
                    continue
                elif code == "held" or "another coordinator" in str(answer.get("reason", "")):
                    raise PairClaimedError(answer["reason"])
                else:
                    raise ScenarioMismatchError(str(answer.get("reason", "refused")))
        missing = [r for r in roles if r not in joined]
        if not missing or time.monotonic() >= deadline:
            return missing


def skew_refusal(clocks: dict, clock: str) -> str | None:
    """Why a run cannot go on with these clocks (``role -> (offset s, round trip s)``,
    :func:`claim`'s), or None. Under the wall clock every command's stamp is judged by
    the agent's clock: one ahead by more than :data:`CLOCK_OFFSET_MAX` (beyond what the
    round trip leaves uncertain) takes them as old and never moves, one behind applies
    them late. Under the sim clock stamps judge nothing (they are recorded)."""
    if clock != "wall":
        return None
    for role, (offset, rtt) in sorted(clocks.items()):
        if abs(offset) - rtt / 2 > CLOCK_OFFSET_MAX:
            way = "ahead of" if offset > 0 else "behind"
            return (
                f"the {role}'s clock is {abs(offset):.3f} s {way} the coordinator's "
                f"(measured at the claim, round trip {rtt * 1e3:.1f} ms; the bound is "
                f"{CLOCK_OFFSET_MAX:g} s): under the wall clock its commands would be judged "
                "by it — synchronise the clocks (chrony, NTP) or run --clock sim"
            )
    return None
