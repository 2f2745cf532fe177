"""A scenario run in one process: set up (:func:`~common.assembly.setup.setup`), then
driven by :func:`~common.sim.simulate.simulate_setup`."""

from __future__ import annotations

import time

from common.assembly.setup import setup
from common.assembly.spec import RunSpec
from common.config.scenario import Scenario
from common.sim.simulate import SimResult, simulate_setup

__all__ = ["SimResult", "simulate"]


def simulate(sc: Scenario, spec: RunSpec | str, **choices) -> SimResult:
    """Run a whole scenario in one process and return its trajectory and summary.

    Args:
        sc: the scenario.
        spec: what the run is (:class:`~common.assembly.spec.RunSpec`), or a scheme's name
            with the choices of :func:`~common.assembly.setup.setup` as keywords
            (``arm_law``, ``base_model``, ``planner``, ``variant``; None: the scenario's).

    Returns:
        The :class:`~common.sim.simulate.SimResult`: trajectory, summary and set-up.

    Raises:
        ConfigError: a choice that is unknown or does not apply to the scheme.
    """
    t0 = time.perf_counter()
    return simulate_setup(setup(sc, spec, **choices), t0)
