"""Nothing a user types ends in a traceback: every numeric scenario key (read from the
schema, so a new key is covered without editing this file) fed extreme values through
the command line ends with exit 0, 1 or 2 — a refused value in one
``rendezvous: error:`` line."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.config.schema import schema_keys
from coordinator.cli import main

NUMERIC = ("float", "int", "floats", "ints", "vec3s", "mount")
EXTREMES = ["0", "-0.0", "1e308", "-1e308", "nan", "inf", "-inf", "1e-300", "-1e-300",
            "1" + "0" * 30, "-" + "1" + "0" * 30, "9223372036854775807", "'pi/0'", "'-pi/0'"]  # fmt: skip


KEYS = [(name, f) for name, f in schema_keys() if f.kind in NUMERIC]


def _literal(field, x: str) -> str:
    """``x`` as the key's TOML value: itself, a list with ``x`` first, or a mount table."""
    if field.kind in ("float", "int"):
        return x
    if field.kind == "mount":
        return f"{{xyz = [{x}, 0, 0]}}"
    if field.kind == "vec3s":
        return f"[[{x}, 0, 0]]"
    n = field.length or max(len(field.default), 1)
    rest = [str(v) for v in (field.default or [0] * n)][1:n]
    return "[" + ", ".join([x, *rest]) + "]"


def test_the_numeric_keys_are_read_from_the_schema():
    names = {k for k, _ in KEYS}
    assert {"sim.duration", "sim.dt", "task.phi_d", "arm.q0", "base.start", "faults.drop",
            "planner.redundancy.alpha", "planner.redundancy.steps", "camera.width"} <= names  # fmt: skip
    assert len(KEYS) > 80


@pytest.mark.parametrize(
    "override",
    ["task.phi_d='pi/0'", "task.phi_d='-pi/0'", "sim.duration=1e308", "sim.dt=1e308",
     "sim.duration=1e15", "sim.duration=1e300", "sim.dt=1e-300", "sim.duration=1e6",
     "planner.redundancy.alpha=1e308", "base.start=[1e308, 0, 0]",
     "arm.q0=[0, 0, 'pi/0', 0, 0, 0, 0]", "faults.drop=5"],
)  # fmt: skip
def test_the_inputs_found_by_trying_are_refused_in_one_line(override, capsys):
    code = main(["plan", "--set", override])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("rendezvous: error:"), err


@settings(
    max_examples=int(os.environ.get("EXTREME_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(key=st.sampled_from(KEYS), value=st.sampled_from(EXTREMES),
       scheme=st.sampled_from(["offline", "online"]))  # fmt: skip
def test_every_numeric_key_at_an_extreme_ends_cleanly(key, value, scheme, capsys):
    name, field = key
    out = Path(tempfile.mkdtemp(prefix="extreme-"))
    # a short run: the mechanism, not the thesis's numbers (the key's value wins when it
    # is sim.duration itself: the later override)
    argv = ["simulate", scheme, "--no-plots", "--json", "--out", str(out / "run"),
            "--set", "sim.duration=0.3", "--set", f"{name}={_literal(field, value)}"]  # fmt: skip
    capsys.readouterr()  # the fixture is shared by the examples: start from nothing
    code = main(argv)  # an exception escaping here is the traceback a user would see
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, err
    if code == 2:
        assert err.startswith("rendezvous: error:") and err.count("\n") == 1, err
