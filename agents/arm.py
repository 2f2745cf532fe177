"""The arm agent: ``rendezvous agent arm`` or ``python -m agents.arm``."""

from __future__ import annotations

import sys

from agents.adapters import ArmAdapter
from agents.main import main as _main
from common.sim.robots import make_arm_plant

__all__ = ["main", "make_adapter"]


def make_adapter(sc, args) -> ArmAdapter:
    """The iiwa of the scenario (``sim.plant``: kinematic or its MuJoCo physics): starts
    at ``arm.q0``; clamps to the URDF limits when ``arm_control.joint_limits`` is not
    ``none`` (as the simulation does); its driver enforces the ``[safety]`` limits
    whatever it is told."""
    from common.assembly.factory import arm_from_scenario, joint_bounds

    arm = arm_from_scenario(sc)
    return ArmAdapter(make_arm_plant(sc, arm, joint_bounds(sc, arm)))


def main(argv=None) -> int:
    return _main("arm", make_adapter, argv)


if __name__ == "__main__":
    sys.exit(main())
