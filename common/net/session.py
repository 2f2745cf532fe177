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
"""

from __future__ import annotations

import hmac
import secrets
import time
from collections import OrderedDict

import msgpack

from common.core.errors import ConfigError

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
]

CHALLENGE_TTL = 30.0
"""Seconds an agent's challenge stays answerable."""
HELD_FOR = 3.0
"""Seconds without a signed word from the bound coordinator after which the pair is free
(its heartbeat comes every :data:`HEARTBEAT` s)."""
HEARTBEAT = 0.25
NONCE_BYTES = 32
_PENDING = 16  # challenges kept (the newest)
_ENDED = 4096  # ended sessions remembered (the newest)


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


def describe(sc, clock: str, **run) -> dict:
    """Everything that shapes the run, flat: every scenario key (but its name and
    description), the clock, and ``run`` (base model, and in the decentralized mode
    the scheme, variant, law and planner the robot runs)."""
    d = {k: v for k, v in _flatten(sc.to_dict()).items() if k not in ("name", "description")}
    d["run.clock"] = clock
    d.update({f"run.{k}": v for k, v in run.items() if v is not None})
    return d


def first_difference(mine: dict, theirs: dict) -> str | None:
    """The first of ``mine``'s keys whose value ``theirs`` does not share, as a line."""
    for key, value in mine.items():
        other = theirs.get(key, "<missing>")
        if other != value:
            return f"{key} = {other!r} at the coordinator, {value!r} at the agent"
    return None


def join_reply(ok: bool, reason: str = "") -> bytes:
    return msgpack.packb({"ok": ok, "reason": reason}, use_bin_type=True)


def challenge_request() -> bytes:
    """The coordinator's first step: ask the agent for a nonce."""
    return msgpack.packb({"challenge": True}, use_bin_type=True)


def claim_request(run: dict, nonce: bytes) -> bytes:
    """The coordinator's second step: the claim, with the agent's nonce."""
    return msgpack.packb({"run": run, "nonce": bytes(nonce)}, use_bin_type=True)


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
        self.pending: OrderedDict = OrderedDict()  # epoch -> (nonce, issued at)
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
            return join_reply(False, "malformed claim"), None, ""
        if msg.get("challenge") is True:
            return self._challenge(epoch), None, ""
        run, nonce = msg.get("run"), msg.get("nonce")
        if not isinstance(run, dict) or not isinstance(nonce, bytes):
            return join_reply(False, "malformed claim"), None, ""
        if self.bound == epoch:  # the same claim again (a lost reply): joined already
            return join_reply(True), None, ""
        refusal = self._refusal(epoch, nonce, alive)
        if refusal is not None:
            self.refused += 1
            return join_reply(False, refusal), None, ""
        diff = first_difference(self.description, run)
        if diff is not None:
            why = f"the {self.role} agent runs another scenario: {diff}"
            return join_reply(False, why), "mismatch", diff
        self.bound, self.last_heard = epoch, self.clock()
        return join_reply(True), "bound", ""

    def _challenge(self, epoch: int) -> bytes:
        nonce = secrets.token_bytes(NONCE_BYTES)
        self.pending[epoch] = (nonce, self.clock())
        self.pending.move_to_end(epoch)
        while len(self.pending) > _PENDING:
            self.pending.popitem(last=False)
        return msgpack.packb({"ok": True, "nonce": nonce}, use_bin_type=True)

    def _refusal(self, epoch: int, nonce: bytes, alive: set) -> str | None:
        if epoch in self.ended:
            return f"session {epoch:016x} has ended: a new claim is a new session"
        issued = self.pending.pop(epoch, None)
        if issued is None or not hmac.compare_digest(issued[0], nonce):
            return "not an answer to this agent's challenge (a replayed claim?)"
        if self.clock() - issued[1] > CHALLENGE_TTL:
            return "the challenge expired"
        if self.held(alive):
            return f"pair {self.pair!r} is held by another coordinator"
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
        self.ended[epoch] = None
        while len(self.ended) > _ENDED:
            self.ended.popitem(last=False)
        if self.bound == epoch:
            self.bound = None


def _answer(reply: bytes) -> dict | None:
    try:
        answer = msgpack.unpackb(reply, raw=False)
        return answer if isinstance(answer, dict) else None
    except (ValueError, TypeError, msgpack.UnpackException):
        return None  # not an answer (an unsigned deployment's noise)


def claim(bus, keys, roles, describe, deadline: float) -> list:
    """The coordinator's half: claim every agent of ``roles`` for the bus's epoch, each
    with the answer to its challenge and the description of its run.

    Args:
        bus: the coordinator's :class:`~common.security.auth.SecureBus`.
        keys: the pair's :class:`~common.core.keys.Keys`.
        roles: the agents to claim; describe: ``describe(role) -> dict``.
        deadline: ``time.monotonic()`` after which the unanswered are given up.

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
            for reply in bus.query(keys.join(role), challenge_request(), timeout=1.0):
                got = (_answer(reply) or {}).get("nonce")
                nonce = got if isinstance(got, bytes) else nonce
            if nonce is None:
                continue
            for reply in bus.query(
                keys.join(role), claim_request(describe(role), nonce), timeout=1.0
            ):
                answer = _answer(reply)
                if answer is None:
                    continue
                if answer.get("ok"):
                    joined.add(role)
                elif "another coordinator" in str(answer.get("reason", "")):
                    raise PairClaimedError(answer["reason"])
                else:
                    raise ScenarioMismatchError(str(answer.get("reason", "refused")))
        missing = [r for r in roles if r not in joined]
        if not missing or time.monotonic() >= deadline:
            return missing
