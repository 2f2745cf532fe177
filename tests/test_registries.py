"""The behaviour registries: every table's names are the choices offered everywhere, and
a new arm law is one file plus one registration — also from outside the package,
through the ``rendezvous.arm_laws`` entry-point group."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from common.control import laws

ARM_LAWS = laws.names()

PLUGIN = '''
"""A law of a third party: law 2 with its own, slower null-space gain."""

from common.control.laws import ArmLaw, LawInput
from common.core.fields import F


class SlowNullspace(ArmLaw):
    name = "z-nullspace-slow"
    order = 5
    params = {
        "k_z": F("float", 7.0, "gain on the z error (1/s)", minimum=0.0),
        "k_q": F("float", 2.5, "null-space gain towards qf (1/s)", minimum=0.0, maximum=50.0),
    }

    def qdot(self, x: LawInput):
        from common.control.arm_laws import law_z_nullspace

        p = x.params  # its own section: [arm_control.z-nullspace-slow]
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


def _plugin(tmp_path, name: str, code: str, group: str, entry: str) -> dict:
    """A package ``name`` on a path of its own, offering ``entry`` (``choice = module:obj``)
    in the entry-point group ``group``; the environment of a process that sees it."""
    root = tmp_path / "site"
    (root / name).mkdir(parents=True)
    (root / name / "__init__.py").write_text(textwrap.dedent(code))
    dist = root / f"{name}-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(f"[{group}]\n{entry}\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), *sys.path])}


def _cli(env, *argv):
    return subprocess.run([sys.executable, "-m", "coordinator.cli", *argv],
                          capture_output=True, text=True, timeout=300, env=env)  # fmt: skip


def _run_json(env, tmp_path, tag: str, *argv) -> dict:
    p = _cli(env, *argv, "--no-plots", "--json", "--out", str(tmp_path / tag))
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def test_a_law_is_one_file_and_one_registration_also_from_outside(tmp_path):
    """A package on the path with an entry point in ``rendezvous.arm_laws``: its law is
    a choice of the command line and the scenario, and runs."""
    env = _plugin(tmp_path, "slowlaw", PLUGIN, "rendezvous.arm_laws",
                  "z-nullspace-slow = slowlaw:SlowNullspace")  # fmt: skip
    keys = _cli(env, "scenarios", "--keys").stdout
    assert "arm_control.z-nullspace-slow.k_q" in keys  # its own parameters are keys
    out = {}
    for tag, law, extra in (("law2", "z-nullspace", []), ("slow", "z-nullspace-slow", []),
                            ("slower", "z-nullspace-slow",
                             ["--set", "arm_control.z-nullspace-slow.k_q=1.0"])):  # fmt: skip
        out[tag] = _run_json(env, tmp_path, tag, "simulate", "offline", "--arm-law", law, *extra)
        assert out[tag]["arm_law"] == law
    q = {tag: np.load(tmp_path / tag / "trajectory.npz")["q"] for tag in out}
    assert not np.array_equal(q["law2"], q["slow"])  # its own law ran, with its own gains
    assert not np.array_equal(q["slow"], q["slower"])  # and its own key changes it
    assert abs(out["slow"]["arm"]["z_error"]) < 1e-3  # and it still meets
    p = _cli(env, "simulate", "offline", "--arm-law", "z-nullspace-slow", "--no-plots",
             "--set", "arm_control.z-nullspace-slow.k_q=99")  # fmt: skip
    assert p.returncode == 2 and "k_q: must be <= 50" in p.stderr  # its own bounds
    p = _cli(env, "simulate", "offline", "--arm-law", "no-such-law", "--no-plots")
    assert p.returncode == 2 and "z-nullspace-slow" in p.stderr  # named among the choices


def test_the_objectives_are_one_table_read_everywhere():
    """The objective kinds the schema offers are the table's; each reads its own
    parameters from the scenario."""
    from common.arm.objectives import OBJECTIVES
    from common.assembly.factory import objective_from_scenario
    from common.config.scenario import load_scenario
    from common.config.schema import SCHEMA

    assert SCHEMA["objective"]["kind"].choices == OBJECTIVES.names()
    for kind, cls in OBJECTIVES.items():
        sc = load_scenario("thesis-offline", overrides=[f'objective.kind="{kind}"'])
        obj = objective_from_scenario(sc)
        assert type(obj) is cls and obj.name == kind
        own = SCHEMA["objective"].get(kind, {})
        assert set(own) == set(cls.params)  # its own section holds its own keys
        for key, field in cls.params.items():
            if field.kind == "float":  # each key reaches the objective it belongs to
                sc = load_scenario("thesis-offline", overrides=[
                    f'objective.kind="{kind}"', f"objective.{kind}.{key}=0.25"])  # fmt: skip
                assert objective_from_scenario(sc).describe()[key] == 0.25


OBJECTIVE_PLUGIN = '''
"""An objective of a third party: manipulability, weighted."""

from common.arm.objectives import Manipulability
from common.core.fields import F


class Weighted(Manipulability):
    name = "weighted-manipulability"
    order = 9
    params = {"weight": F("float", 1.0, "the weight w of w·μ", minimum=0.0, maximum=100.0)}

    def __init__(self, weight=1.0, **kw):
        super().__init__(**kw)
        self.weight = weight

    def value(self, arm, ts):
        return self.weight * super().value(arm, ts)

    def exact(self, arm, ts):
        mu, g = super().exact(arm, ts)
        return self.weight * mu, self.weight * g

    def describe(self):
        return {**super().describe(), "weight": self.weight}
'''


def test_an_objective_with_its_own_parameters_is_one_file_from_outside(tmp_path):
    """An objective in the entry-point group ``rendezvous.objectives``: a choice of
    objective.kind with its own section, which the planner optimises."""
    env = _plugin(tmp_path, "weighted", OBJECTIVE_PLUGIN, "rendezvous.objectives",
                  "weighted-manipulability = weighted:Weighted")  # fmt: skip
    assert "objective.weighted-manipulability.weight" in _cli(env, "scenarios", "--keys").stdout
    h = {}
    for w in (1.0, 3.0):
        p = _cli(env, "plan", "--scenario", "thesis-offline", "--json", "--set",
                 'objective.kind="weighted-manipulability"', "--set",
                 f"objective.weighted-manipulability.weight={w}")  # fmt: skip
        assert p.returncode == 0, p.stderr
        out = json.loads(p.stdout)
        assert out["objective"]["kind"] == "weighted-manipulability"
        assert out["objective"]["weight"] == w
        h[w] = out["H"]
    assert h[3.0] > 2.5 * h[1.0] > 0  # its own parameter reached the planner


def test_a_fault_parameter_is_declared_once():
    """FaultSpec's fields are the scenario's [faults] keys (with their bounds), the keys a
    per-link override accepts, and — where a field declares one — a command-line flag."""
    from dataclasses import fields

    from common.assembly.network import network_config
    from common.config.scenario import load_scenario
    from common.config.schema import SCHEMA
    from common.net.faults import FaultSpec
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
    from agents.main import agent_parser
    from common.config.schema import SCHEMA
    from common.perception.sensing import TABLE, names
    from coordinator.cli import build_parser

    assert names() == ("network", "camera") == SCHEMA["network"]["sensing"].choices
    assert _choices(build_parser(), "sensing", "simulate") == names()
    for name, mode in TABLE.items():
        assert mode.name == name and mode.arm_stream in ("ee_state", "arm_world")
    assert "sensing" not in {a.dest for a in agent_parser("base")._actions}  # the scenario's


def test_the_base_models_are_one_table_read_everywhere():
    from agents.main import agent_parser
    from common import base
    from common.config.schema import SCHEMA
    from coordinator.cli import build_parser

    assert base.names() == ("unicycle", "diff-drive", "car") == SCHEMA["base"]["model"].choices
    for command in ("simulate", "run"):
        assert _choices(build_parser(), "base", command) == base.names()
    assert _choices(agent_parser("base"), "base") == base.names()
    for name, model in base.TABLE.items():
        assert model.name == name and isinstance(model, base.BaseModel)
        assert model.body in ("diff-drive", "car")


def test_what_a_base_model_cannot_do_is_refused_by_its_table():
    """The online scheme, the physics plant and the compiled path ask the model."""
    from common.assembly.setup import setup
    from common.config.scenario import load_scenario
    from common.core.errors import ConfigError

    with pytest.raises(ConfigError, match="online scheme drives a unicycle or diff-drive"):
        setup(load_scenario("thesis-online"), "online", base_model="car")
    sc = load_scenario("thesis-offline", overrides=['sim.plant="mujoco"'])
    with pytest.raises(
        ConfigError,
        match=r"mujoco models a unicycle or diff-drive base; base\.model = car is not one",
    ):
        setup(sc, "offline", base_model="car")
    from common.compiled.fastsim import applies

    st = setup(load_scenario("thesis-offline", overrides=["sim.compiled=true"]), "offline",
               base_model="car")  # fmt: skip
    assert "base model car" in applies(st)


BASE_PLUGIN = '''
"""A base of a third party: the unicycle integrated exactly (along the arc), not by the
thesis's midpoint rule."""

import math

from common.base import BaseModel
from common.base.unicycle import PoseRegulator, Unicycle


class ArcUnicycle(BaseModel):
    name = "arc-unicycle"
    order = 10
    online = True
    params = Unicycle.params  # driven by the unicycle's pose regulation, with its gains
    section = "base_control.unicycle"

    def step(self, pose, u, dt):
        (v, w), (x, y, th) = u, pose
        if abs(w) < 1e-9:
            return x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th
        return (x + v / w * (math.sin(th + w * dt) - math.sin(th)),
                y - v / w * (math.cos(th + w * dt) - math.cos(th)), th + w * dt)

    def offline_controller(self, own, gains, goal):
        return PoseRegulator(own, gains, goal)
'''


def test_a_base_model_is_one_file_and_one_registration_also_from_outside(tmp_path):
    """A model from an entry point in ``rendezvous.base_models``: a choice of the scenario
    and the command line, integrated by its own plant step in one process and in the
    base agent, driven by its own controller, refused where it declares it cannot go."""
    env = _plugin(tmp_path, "arcbase", BASE_PLUGIN, "rendezvous.base_models",
                  "arc-unicycle = arcbase:ArcUnicycle")  # fmt: skip
    assert "arc-unicycle" in _cli(env, "scenarios", "--keys").stdout
    _run_json(env, tmp_path, "mid", "simulate", "offline")
    arc = _run_json(env, tmp_path, "arc", "simulate", "offline", "--base", "arc-unicycle")
    assert arc["base_model"] == "arc-unicycle" and arc["rendezvous"]["success"]
    a = np.load(tmp_path / "mid" / "trajectory.npz")["base"]
    b = np.load(tmp_path / "arc" / "trajectory.npz")["base"]
    assert 0 < np.abs(a - b).max() < 1e-3  # its own integration ran: close, not the same
    dist = _run_json(env, tmp_path, "dist", "run", "offline", "--base", "arc-unicycle")
    c = np.load(tmp_path / "dist" / "trajectory.npz")["base"]
    assert dist["base_model"] == "arc-unicycle"
    np.testing.assert_array_equal(b, c)  # the base agent's plant is the same model
    p = _cli(env, "simulate", "offline", "--base", "no-such-base", "--no-plots")
    assert p.returncode == 2 and "arc-unicycle" in p.stderr
    p = _cli(env, "simulate", "offline", "--base", "arc-unicycle", "--plant", "mujoco",
             "--no-plots")  # fmt: skip
    assert p.returncode == 2 and "base.model = arc-unicycle is not one" in p.stderr


FAULT_PLUGIN = '''
"""A fault of a third party: an outage of the link during a window of time."""

from common.net.faults import FaultModel, param


class Outage(FaultModel):
    name = "outage"
    order = 10
    params = (
        param("outage_start", 0.0, "when the outage begins (s)", "seconds"),
        param("outage_length", 0.0, "how long the link is down (s); 0: never",
              "seconds", flag=("outage-s", 1.0, "link outage length (faults.outage_length)")),
    )
    switches = ("outage_length",)

    def copies(self, spec, state, rng, n, t_sent, stats):
        start = spec.outage_start
        return 0 if start <= t_sent < start + spec.outage_length - 1e-9 else n
'''


def test_a_fault_model_is_one_file_and_one_registration_also_from_outside(tmp_path):
    """A model from an entry point in ``rendezvous.fault_models``: its parameters are
    scenario keys, per-link overrides and a flag, and it acts on the links it is put on
    — on nothing else, and on each exactly in its window."""
    env = _plugin(tmp_path, "outage", FAULT_PLUGIN, "rendezvous.fault_models",
                  "outage = outage:Outage")  # fmt: skip
    keys = _cli(env, "scenarios", "--keys").stdout
    assert "faults.outage_start" in keys and "faults.outage_length" in keys
    assert "--outage-s" in _cli(env, "simulate", "--help").stdout
    out = _run_json(env, tmp_path, "out", "simulate", "online", "--mode", "decentralized",
                    "--link", "ee_state:outage_length=2", "--set", "faults.outage_start=5")  # fmt: skip
    links = out["network"]["links"]
    assert links["ee_state"]["dropped"] == 200  # 2 s of 100 Hz messages, sent in [5, 7)
    assert links["base_phase"]["dropped"] == 0
    assert links["ee_state"]["delivered"] == links["ee_state"]["offered"] - 200
    whole = _run_json(env, tmp_path, "whole", "simulate", "online", "--mode", "decentralized",
                      "--outage-s", "1")  # fmt: skip
    assert all(s["dropped"] == 100 for s in whole["network"]["links"].values())
    p = _cli(env, "simulate", "online", "--set", "faults.outage_length=-1", "--no-plots")
    assert p.returncode == 2 and "faults.outage_length" in p.stderr


SENSING_PLUGIN = '''
"""A sensing mode of a third party: a motion-capture system that measures the end
effector's pose at camera.fps with 1 mm of noise, after camera.latency — through the
camera's filter (its view), with no rendering."""

from types import SimpleNamespace

import numpy as np

from common.perception.sensing import SensingMode


class Mocap:
    def __init__(self, setup, dt):
        self.period = max(1, round(1.0 / (setup.cam.fps * dt)))
        self.rng = np.random.default_rng(setup.seed)
        self.frames = []

    def due(self, tick):
        return tick % self.period == 0

    def capture(self, tick, t, q, pose, truth_p, truth_a, view):
        p = np.asarray(truth_p) + self.rng.normal(0.0, 1e-3, 3)
        self.frames.append((t, "mocap", True, [], float(np.linalg.norm(p - truth_p)), 0.0, 0.0))
        view.offer(t, SimpleNamespace(p=p, centres=p, a=np.asarray(truth_a)), 0.0)

    def report(self, view):
        return {"frames": len(self.frames), **view.counts}


class MocapSensing(SensingMode):
    name = "mocap"
    order = 10
    decentralized_online_only = True
    arm_stream = "arm_world"

    def base_sensor(self, setup, dt):
        from common.perception.camera_view import CameraEEView

        return Mocap(setup, dt), CameraEEView(setup, dt)
'''


def test_a_sensing_mode_is_one_file_and_one_registration_also_from_outside(tmp_path):
    """A mode from an entry point in ``rendezvous.sensing_modes``: a choice of the
    scenario and the command line, refused outside the decentralized online scheme, and
    the base's only source of the end effector, in one process and in the agents."""
    env = _plugin(tmp_path, "mocap", SENSING_PLUGIN, "rendezvous.sensing_modes",
                  "mocap = mocap:MocapSensing")  # fmt: skip
    assert "mocap" in _cli(env, "scenarios", "--keys").stdout
    argv = ("online", "--variant", "improved", "--mode", "decentralized", "--sensing", "mocap")
    one = _run_json(env, tmp_path, "one", "simulate", *argv)
    assert one["rendezvous"]["success"], one["rendezvous"]
    cam = one["network"]["camera"]
    assert cam["frames"] == 1000 and cam["fixes"] > 990  # every 3rd tick of 3000 (30 fps)
    assert "ee_state" not in one["network"]["links"]  # nothing of the arm heard
    dist = _run_json(env, tmp_path, "dist", "run", *argv)
    assert dist["rendezvous"]["success"]
    p = _cli(env, "simulate", "offline", "--sensing", "mocap", "--no-plots")
    assert p.returncode == 2 and "decentralized online" in p.stderr


PLANNER_PLUGIN = '''
"""A planner of a third party: the null-space iteration with fewer, longer steps."""

from common.core.fields import F
from common.planning.methods import Planner


class Coarse(Planner):
    name = "coarse"
    order = 9
    params = {
        "steps": F("int", 600, "iterations", minimum=1, maximum=100000),
        "alpha": F("float", 0.03, "step (s)", minimum=0.0, exclusive_minimum=True),
    }

    def plan(self, job, own):
        from common.planning.plan import RedundancyParams
        from common.planning.planners import plan_redundancy

        p = RedundancyParams(**job.params["redundancy"]).replace(
            steps=own.steps, alpha=own.alpha, kernel="numpy")
        return plan_redundancy(job.arm, job.objective, job.target, p, job.stop)
'''


def test_a_planner_with_its_own_parameters_is_one_file_from_outside(tmp_path):
    """A planner in the entry-point group ``rendezvous.planners``: a choice of --method,
    --planner and planner.method, with its own section, and it plans."""
    env = _plugin(tmp_path, "coarse", PLANNER_PLUGIN, "rendezvous.planners",
                  "coarse = coarse:Coarse")  # fmt: skip
    assert "planner.coarse.steps" in _cli(env, "scenarios", "--keys").stdout
    runs = {}
    for steps in (600, 900):
        p = _cli(env, "plan", "--scenario", "thesis-offline", "--method", "coarse", "--json",
                 "--set", f"planner.coarse.steps={steps}")  # fmt: skip
        assert p.returncode == 0, p.stderr
        runs[steps] = json.loads(p.stdout)
        assert runs[steps]["iterations"] == steps and runs[steps]["converged"]
    assert abs(runs[900]["z_error"]) < 1e-5
    out = _run_json(env, tmp_path, "coarse", "simulate", "offline", "--planner", "coarse")
    assert out["plan"]["iterations"] == 600 and abs(out["arm"]["z_error"]) < 1e-3
    p = _cli(env, "plan", "--method", "nope")
    assert p.returncode == 2 and "coarse" in p.stderr


PLANT_PLUGIN = '''
"""A plant of a third party: the kinematic robots behind actuators that act late."""

from collections import deque

import numpy as np

from common.core.fields import F
from common.sim.plants import TABLE, Plant


class _LateArm:
    def __init__(self, inner, lag):
        self.inner, self.nq = inner, inner.nq
        self.queue = deque([np.zeros(inner.nq)] * lag)

    @property
    def qdot(self):
        return self.inner.qdot

    def command(self, qdot):
        self.queue.append(np.array(qdot, dtype=float))
        self.inner.command(self.queue.popleft())

    def advance(self, dt):
        self.inner.advance(dt)

    def read(self):
        return self.inner.read()


class _LateBase:
    def __init__(self, inner, lag):
        self.inner = inner
        self.queue = deque([inner.u] * lag)

    u = property(lambda self: self.inner.u)

    def command(self, u):
        self.queue.append(tuple(u))
        self.inner.command(self.queue.popleft())

    def advance(self, dt):
        self.inner.advance(dt)

    def read(self):
        return self.inner.read()


class Delayed(Plant):
    name = "delayed"
    order = 9
    params = {"lag": F("int", 3, "ticks between a command and its action", minimum=0,
                       maximum=100)}

    def arm(self, sc, arm, limits, safety):
        inner = TABLE.get("kinematic").arm(sc, arm, limits, safety)
        return _LateArm(inner, sc.get("sim.delayed.lag"))

    def base(self, sc, model, safety):
        inner = TABLE.get("kinematic").base(sc, model, safety)
        return _LateBase(inner, sc.get("sim.delayed.lag"))
'''


def test_a_plant_with_its_own_parameters_is_one_file_from_outside(tmp_path):
    """A plant in the entry-point group ``rendezvous.plants``: a choice of sim.plant and
    of the agents' --plant with its own section; it runs in one process and as agents
    over Zenoh, and the two trajectories are the same bit for bit."""
    env = _plugin(tmp_path, "lateplant", PLANT_PLUGIN, "rendezvous.plants",
                  "delayed = lateplant:Delayed")  # fmt: skip
    assert "sim.delayed.lag" in _cli(env, "scenarios", "--keys").stdout
    late = ["--set", 'sim.plant="delayed"', "--set", "sim.delayed.lag=5"]
    base = _run_json(env, tmp_path, "kinematic", "simulate", "online", "--variant", "improved")
    one = _run_json(env, tmp_path, "one", "simulate", "online", "--variant", "improved", *late)
    p = _cli(env, "run", "online", "--variant", "improved", *late, "--pair",
             f"late{os.getpid()}", "--out", str(tmp_path / "agents"), "--no-plots", "--json")  # fmt: skip
    assert p.returncode == 0, p.stderr
    q = {
        tag: np.load(tmp_path / tag / "trajectory.npz")["q"]
        for tag in ("kinematic", "one", "agents")
    }
    assert not np.array_equal(q["kinematic"], q["one"])  # its actuators acted late
    np.testing.assert_array_equal(q["one"], q["agents"])  # the same in both drivers
    assert one["rendezvous"]["success"] and base["rendezvous"]["success"]


ESTIMATOR_PLUGIN = '''
"""An estimator of a third party: the newest message, extrapolated along the rate of
the last two (for a bounded horizon)."""

import numpy as np

from common.control.estimators import Estimator
from common.core.fields import F


class _Extrapolate:
    def __init__(self, horizon):
        self.horizon, self.last, self.prev, self.used, self.ignored = horizon, None, None, 0, 0

    def control(self, t, u):
        pass

    def update(self, z, t):
        if self.last is not None and t <= self.last[0]:
            self.ignored += 1
            return False
        self.prev, self.last, self.used = self.last, (t, np.asarray(z, float)), self.used + 1
        return True

    def estimate(self, now):
        if self.last is None:
            return None
        t1, z1 = self.last
        if self.prev is None or t1 <= self.prev[0]:
            return z1
        t0, z0 = self.prev
        return z1 + (z1 - z0) / (t1 - t0) * min(now - t1, self.horizon)

    def stats(self):
        return {"used": self.used, "ignored": self.ignored}


class Extrapolating(Estimator):
    name = "extrapolate"
    order = 9
    params = {"horizon": F("float", 0.2, "extrapolate at most this far (s)", minimum=0.0)}

    def arm(self, own, nq, dt, compiled=False):
        return _Extrapolate(own.horizon)

    def base(self, own, dt, compiled=False, lateral=False):
        return _Extrapolate(own.horizon)

    def end_effector(self, own, dt):
        return _Extrapolate(own.horizon)
'''


def test_an_estimator_with_its_own_parameters_is_one_file_from_outside(tmp_path):
    """An estimator in the entry-point group ``rendezvous.estimators``: a choice of
    network.estimator and --estimator with its own section, which the central unit
    runs — in one process and over agents alike."""
    env = _plugin(tmp_path, "extrap", ESTIMATOR_PLUGIN, "rendezvous.estimators",
                  "extrapolate = extrap:Extrapolating")  # fmt: skip
    assert "network.extrapolate.horizon" in _cli(env, "scenarios", "--keys").stdout
    faulted = ["--variant", "improved", "--delay-ms", "100"]
    hold = _run_json(env, tmp_path, "hold", "simulate", "online", *faulted)
    ext = ["--estimator", "extrapolate", "--set", "network.extrapolate.horizon=0.1"]
    one = _run_json(env, tmp_path, "one", "simulate", "online", *faulted, *ext)
    assert one["network"]["estimator"] == "extrapolate"
    p = _cli(env, "run", "online", *faulted, *ext, "--pair", f"ext{os.getpid()}", "--out",
             str(tmp_path / "agents"), "--no-plots", "--json")  # fmt: skip
    assert p.returncode == 0, p.stderr
    q = {t: np.load(tmp_path / t / "trajectory.npz")["q"] for t in ("hold", "one", "agents")}
    assert not np.array_equal(q["hold"], q["one"])  # its estimates drove the run
    np.testing.assert_array_equal(q["one"], q["agents"])  # the same in both drivers
    assert "success" in hold["rendezvous"] and "success" in one["rendezvous"]


# ---------------------------------------------- a base whose command is its own type
OMNI = (Path(__file__).parent / "plugins" / "omnibase.py").read_text()

OMNI_ROS2 = """
import json, sys, threading, time

import rclpy
from geometry_msgs.msg import Twist

from common.base import base_model
from common.config.scenario import load_scenario
from common.ros2.plants import ros_base
from common.ros2.robots import SimulatedRobot

# the twist is what this proves; the stale guard (10 ticks) has tests of its own and a busy
# CI host once held the simulated robot's odometry back 112 ms
sc = load_scenario("thesis-offline", overrides=['base.model="omni"', 'sim.plant="ros2"',
                                                 "ros2.stale_periods=100"])
robot = SimulatedRobot("base", load_scenario("thesis-offline", overrides=['base.model="omni"']))
stop = threading.Event()
runner = threading.Thread(target=robot.run, args=(stop,), daemon=True)
runner.start()
plant = ros_base(sc, None, base_model("omni"))  # waits for the robot's first odometry
rclpy.init(args=[])
node = rclpy.create_node("omni_listener")
heard = []
node.create_subscription(Twist, "/cmd_vel",
                         lambda m: heard.append((m.linear.x, m.linear.y, m.angular.z)), 10)
start = plant.read()
deadline = time.monotonic() + 60.0  # waits for the condition, not for a time: discovery
moved = lambda p: ((p[0] - start[0]) ** 2 + (p[1] - start[1]) ** 2) ** 0.5
while (not heard or moved(plant.read()) < 0.06) and time.monotonic() < deadline:
    plant.command((0.0, 0.2, 0.0))  # sideways only
    rclpy.spin_once(node, timeout_sec=0.01)
end, u = plant.read(), plant.u
plant.command((0.0, 0.0, 0.0))
stop.set()
print(json.dumps({"start": start, "end": end, "heard": heard[-1], "u": u}), flush=True)
# everything left in order: a ROS thread still spinning at exit aborts the interpreter
# ("terminate called without an active exception", seen once on CI after the print)
runner.join()
robot.close()
plant.close()
node.destroy_node()
rclpy.shutdown()
"""


def test_a_base_with_its_own_command_type_is_one_file_from_outside(tmp_path):
    """An omnidirectional base (``(vx, vy, ω)``) from an entry point: its own parameters
    are keys; it meets in one process, its trajectory's ``u`` holds its three components
    and it moved sideways; over agent processes the trajectory is the same bit for bit,
    and so with the Kalman filter (predicting sideways motion) over a faulted network;
    a plant that cannot carry its command refuses it in one line, and the online scheme
    (a unicycle's law) does too."""
    env = _plugin(tmp_path, "omnibase", OMNI, "rendezvous.base_models", "omni = omnibase:Omni")
    keys = _cli(env, "scenarios", "--keys").stdout
    assert "base_control.omni.k_theta" in keys and "omni" in keys
    one = _run_json(env, tmp_path, "one", "simulate", "offline", "--base", "omni")
    assert one["base_model"] == "omni" and one["rendezvous"]["success"], one["rendezvous"]
    T = np.load(tmp_path / "one" / "trajectory.npz")
    assert T["u"].shape == (len(T["t"]), 3)
    np.testing.assert_array_equal(T["vy"], T["u"][:, 1])  # its twist is its command
    assert np.abs(T["vy"]).max() > 0.5  # it drove sideways, at up to v_max
    header = (tmp_path / "one" / "trajectory.csv").read_text().split("\n", 1)[0].split(",")
    assert {"u_0", "u_1", "u_2", "vy", "vy_applied"} <= set(header)
    _run_json(env, tmp_path, "agents", "run", "offline", "--base", "omni")
    D = np.load(tmp_path / "agents" / "trajectory.npz")
    for name in T.files:
        np.testing.assert_array_equal(T[name], D[name], err_msg=name)
    faulted = ("offline", "--base", "omni", "--mode", "centralized", "--estimator", "kf",
               "--delay-ms", "100", "--drop", "0.2")  # fmt: skip
    kf = _run_json(env, tmp_path, "kf", "simulate", *faulted)
    assert kf["rendezvous"]["success"], kf["rendezvous"]
    _run_json(env, tmp_path, "kf-agents", "run", *faulted)
    a, b = (np.load(tmp_path / d / "trajectory.npz") for d in ("kf", "kf-agents"))
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    p = _cli(env, "simulate", "offline", "--base", "omni", "--plant", "mujoco", "--no-plots")
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert "base.model = omni is not one (its command (vx, vy, w)" in p.stderr
    p = _cli(env, "simulate", "online", "--base", "omni", "--no-plots")
    assert p.returncode == 2 and "base.model = omni is not one" in p.stderr


def test_an_omnidirectional_base_publishes_and_drives_a_full_twist_on_ros2(tmp_path):
    """On the ROS 2 plant the omni's command is a whole Twist: a plain node hears
    ``linear.y``, and the simulated ROS 2 robot of the same model moves sideways on it
    (0.2 m/s across its heading, from when the first Twist reached it)."""
    pytest.importorskip("rclpy", reason="the ROS 2 wheels (the ros2 extra) are not installed")
    env = _plugin(tmp_path, "omnibase", OMNI, "rendezvous.base_models", "omni = omnibase:Omni")
    domain = 1 + (os.getpid() + 57) % 100
    env = {**env, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    p = subprocess.run([sys.executable, "-c", OMNI_ROS2], capture_output=True, text=True,
                       timeout=120, env=env)  # fmt: skip
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert r["heard"] == [0.0, 0.2, 0.0] and r["u"] == [0.0, 0.2, 0.0]
    (x0, y0, th), (x1, y1, th1) = r["start"], r["end"]
    across = -(x1 - x0) * np.sin(th) + (y1 - y0) * np.cos(th)  # along the base's own y
    ahead = (x1 - x0) * np.cos(th) + (y1 - y0) * np.sin(th)
    assert across > 0.05 and abs(ahead) < 1e-9 and th1 == th, r  # sideways, and only
