"""The behaviour registries: every table's names are the choices offered everywhere, and
a new arm law is one file plus one registration — also from outside the package,
through the ``rendezvous.arm_laws`` entry-point group."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np

from common.control import laws

ARM_LAWS = laws.names()

PLUGIN = '''
"""A law of a third party: law 2 with half its null-space gain."""

from common.control.laws import ArmLaw, LawInput


class SlowNullspace(ArmLaw):
    name = "z-nullspace-slow"
    order = 5

    def qdot(self, x: LawInput):
        from dataclasses import replace

        from common.control.arm_laws import law_z_nullspace

        p = replace(x.gains, k_q=x.gains.k_q / 2)
        return law_z_nullspace(x.ts, x.qa, x.qa_f, x.zd, x.zdd, p.k_z, p.k_q), None
'''


def _choices(parser, dest: str, command=None):
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return _choices(a.choices[command], dest)
        if a.dest == dest:
            return tuple(a.choices)
    raise AssertionError(dest)


def test_the_arm_laws_are_one_table_read_everywhere():
    from agents.main import agent_parser
    from common.config.schema import SCHEMA
    from coordinator.cli import build_parser

    assert ARM_LAWS == laws.names() == ("task-space", "z-nullspace", "redundancy", "joint-tracking")
    assert SCHEMA["arm_control"]["law"].choices == ARM_LAWS
    for command in ("simulate", "run"):
        assert _choices(build_parser(), "arm_law", command) == ARM_LAWS
    assert _choices(agent_parser("arm"), "arm_law") == ARM_LAWS
    for name, law in laws.TABLE.items():
        assert law.name == name and isinstance(law, laws.ArmLaw)


def test_a_law_is_one_file_and_one_registration_also_from_outside(tmp_path):
    """A package on the path with an entry point in ``rendezvous.arm_laws``: its law is
    a choice of the command line and the scenario, and runs."""
    pkg = tmp_path / "slowlaw"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent(PLUGIN))
    dist = tmp_path / "slowlaw-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: slowlaw\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[rendezvous.arm_laws]\nz-nullspace-slow = slowlaw:SlowNullspace\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}

    def cli(*argv):
        return subprocess.run([sys.executable, "-m", "coordinator.cli", *argv],
                              capture_output=True, text=True, timeout=180, env=env)  # fmt: skip

    assert "z-nullspace-slow" in cli("scenarios", "--keys").stdout
    out = {}
    for law in ("z-nullspace", "z-nullspace-slow"):
        p = cli("simulate", "offline", "--arm-law", law, "--no-plots", "--json",
                "--out", str(tmp_path / law))  # fmt: skip
        assert p.returncode == 0, p.stderr
        out[law] = json.loads(p.stdout)
        assert out[law]["arm_law"] == law
    a = np.load(tmp_path / "z-nullspace" / "trajectory.npz")["q"]
    b = np.load(tmp_path / "z-nullspace-slow" / "trajectory.npz")["q"]
    assert not np.array_equal(a, b)  # its own law ran, and it still meets
    assert abs(out["z-nullspace-slow"]["arm"]["z_error"]) < 1e-3
    p = cli("simulate", "offline", "--arm-law", "no-such-law", "--no-plots")
    assert p.returncode == 2 and "z-nullspace-slow" in p.stderr  # named among the choices


def test_the_objectives_are_one_table_read_everywhere():
    """The objective kinds the schema offers are the table's; each reads its own
    parameters from the scenario."""
    from common.arm.factory import objective_from_scenario
    from common.arm.objectives import OBJECTIVES
    from common.config.scenario import load_scenario
    from common.config.schema import SCHEMA
    from common.core.registry import OBJECTIVE_KINDS

    assert set(OBJECTIVE_KINDS) == set(OBJECTIVES)
    assert SCHEMA["objective"]["kind"].choices == OBJECTIVE_KINDS
    for kind, cls in OBJECTIVES.items():
        sc = load_scenario("thesis-offline", overrides=[f'objective.kind="{kind}"'])
        obj = objective_from_scenario(sc)
        assert type(obj) is cls and obj.name == kind


def test_a_fault_parameter_is_declared_once():
    """FaultSpec's fields are the scenario's [faults] keys (with their bounds), the keys a
    per-link override accepts, and — where a field declares one — a command-line flag."""
    from dataclasses import fields

    from common.config.scenario import load_scenario
    from common.config.schema import SCHEMA
    from common.net.faults import FaultSpec
    from common.net.netconfig import network_config
    from coordinator.cli import build_parser

    names = [f.name for f in fields(FaultSpec)]
    assert [k for k in SCHEMA["faults"] if k != "links"] == names
    for f in fields(FaultSpec):
        assert SCHEMA["faults"][f.name].default == f.default
        sc = load_scenario("thesis-online", overrides=[f'faults.links=["arm_cmd:{f.name}=0.5"]'
                                                       if f.name != "burst" else
                                                       'faults.links=["arm_cmd:burst=2"]'])  # fmt: skip
        link = network_config(sc).links["arm_cmd"]
        assert getattr(link, f.name) == (2.0 if f.name == "burst" else 0.5)
    flags = {a.option_strings[0] for a in build_parser()._subparsers._group_actions[0]
             .choices["simulate"]._actions if a.option_strings}  # fmt: skip
    for f in fields(FaultSpec):
        if f.metadata["flag"] is not None:
            assert f"--{f.metadata['flag'][0]}" in flags


def test_the_sensing_modes_are_one_table_read_everywhere():
    from common.config.schema import SCHEMA
    from common.core.registry import SENSING
    from common.perception.sensing import TABLE, names
    from coordinator.cli import build_parser

    assert names() == SENSING == SCHEMA["network"]["sensing"].choices
    assert _choices(build_parser(), "sensing", "simulate") == SENSING
    for name, mode in TABLE.items():
        assert mode.name == name and mode.arm_stream in ("ee_state", "arm_world")
