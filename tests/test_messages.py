"""Wire messages: round trips are exact, and nothing but DecodeError comes out of bad input."""

import contextlib
import math

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.core.errors import ConfigError
from common.core.keys import Keys, validate_pair
from common.net.messages import (
    MAX_COMMAND,
    ArmCommand,
    ArmState,
    BaseCommand,
    BaseState,
    DecodeError,
    decode,
    encode,
    now_ns,
)

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(
    q=st.lists(finite, min_size=7, max_size=7),
    seq=st.integers(0, 2**40),
    tick=st.integers(0, 10**6),
)
def test_arm_state_round_trip_is_exact(q, seq, tick):
    m = ArmState("arm", seq, tick, now_ns(), tuple(q), tuple(q))
    assert decode(encode(m), ArmState, nq=7) == m


@given(
    u=st.lists(finite, min_size=1, max_size=6), mode=st.sampled_from(["run", "stop", "shutdown"])
)
def test_base_command_round_trip_is_exact(u, mode):
    """A base's command in its model's own components (1 to 6 of them) comes back
    bit for bit, with or without the expected count."""
    m = BaseCommand("coordinator", 1, 2, now_ns(), tuple(u), mode)
    assert decode(encode(m), BaseCommand) == m
    assert decode(encode(m), BaseCommand, nq=len(u)) == m


def test_a_base_command_of_another_model_or_too_long_is_refused():
    """The receiver knows its model's command: two components where three are expected
    is refused, and so are none, or more than MAX_COMMAND, whatever the model."""
    two = encode(BaseCommand("c", 1, 2, 0, (0.1, 0.2), "run"))
    with pytest.raises(DecodeError, match="'u' must be a list of 3"):
        decode(two, BaseCommand, nq=3)
    for u in ((), (0.0,) * (MAX_COMMAND + 1)):
        with pytest.raises(DecodeError, match="'u'"):
            decode(encode(BaseCommand("c", 1, 2, 0, u, "run")), BaseCommand)


@given(st.binary(max_size=300))
def test_random_bytes_only_raise_decode_error(data):
    for cls in (ArmState, BaseState, ArmCommand, BaseCommand):
        with contextlib.suppress(DecodeError):
            decode(data, cls, nq=7)


anything = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=8)
    | st.binary(max_size=8),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c, max_size=4),
    max_leaves=10,
)


@settings(suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(
            [
                "schema",
                "type",
                "sender",
                "seq",
                "tick",
                "stamp",
                "q",
                "qdot",
                "pose",
                "u",
                "mode",
                "x",
            ]
        ),
        anything,
    )
)
def test_arbitrary_maps_only_raise_decode_error(d):
    data = msgpack.packb(d, use_bin_type=True)
    for cls in (ArmState, BaseState, ArmCommand, BaseCommand):
        with contextlib.suppress(DecodeError):
            decode(data, cls, nq=7)


def _valid_arm_cmd():
    return msgpack.unpackb(encode(ArmCommand("coordinator", 1, 0, 5, (0.0,) * 7, "run")))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"schema": 1}, "schema version"),  # the fixed (v, ω, steer) of before
        ({"type": "base_cmd"}, "type"),
        ({"qdot": [0.0] * 6}, "list of 7"),
        ({"qdot": [math.nan] + [0.0] * 6}, "finite"),
        ({"qdot": [math.inf] + [0.0] * 6}, "finite"),
        ({"qdot": [True] + [0.0] * 6}, "finite"),
        ({"seq": -1}, "integer"),
        ({"tick": 1.5}, "integer"),
        ({"sender": ""}, "sender"),
        ({"mode": "dance"}, "mode"),
        ({"extra": 1}, "unknown field"),
    ],
)
def test_each_invalid_field_is_rejected(change, message):
    d = _valid_arm_cmd()
    d.update(change)
    with pytest.raises(DecodeError, match=message):
        decode(msgpack.packb(d), ArmCommand, nq=7)


def test_oversized_payload_is_rejected():
    with pytest.raises(DecodeError, match="at most"):
        decode(b"\x00" * 10_000, ArmCommand, nq=7)


def test_keys_are_namespaced_by_pair():
    a, b = Keys("a"), Keys("b")
    assert a.state("arm") == "rendezvous/a/arm/state" != b.state("arm")
    assert (
        a.role_of("rendezvous/a/base/alive") == "base"
        and a.role_of("rendezvous/b/base/alive") is None
    )
    for bad in ("", "a/b", "a*", "x" * 65, "a b"):
        with pytest.raises(ConfigError):
            validate_pair(bad)
