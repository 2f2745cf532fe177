"""A fleet run's hand-overs again over agent processes (``fleet run --agents``): each one
a distributed lockstep run of its pair — this process its coordinator, the station's arm
and the base each an agent process of its own, a pair id and ephemeral keys (TLS and a
pair secret) of its own — checked against the hand-over of the in-process fleet run, bit
for bit over the ticks it ran.

The agents are told the pair's scenario as the fleet's ``scenario`` plus ``--set`` texts
(:func:`~common.config.overrides.override_texts`): the same table, bit for bit. The
hand-overs run one after another: in lockstep each is its own clock, and where and when
it ran on the floor is the fleet run's (its schedule, its reservations).
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["legs_over_agents"]


def _equal(leg, T) -> list:
    """The arrays of ``T`` that differ from the leg's over the ticks it ran."""
    n = leg.end_i + 1
    if len(T.t) < n:
        return ["length"]
    return [k for k, v in leg.trajectory.head(n).to_dict().items()
            if not np.array_equal(getattr(T, k)[:n], v)]  # fmt: skip


def legs_over_agents(fleet, result, progress=None, pair_prefix: str = "fleet") -> list:
    """Every hand-over of ``result`` (:func:`~common.fleet.run.run_fleet`) run again over
    agent processes; one record each: the task, the pair id, whether its trajectory is the
    in-process one (``equal``, the arrays that differ), how long it took, a failure."""
    from common.assembly.setup import setup
    from common.config.cliargs import scenario_argv
    from common.config.overrides import override_texts
    from common.config.scenario import list_scenarios
    from coordinator.run.driver import RunOptions, run_distributed

    say = progress or (lambda line: None)
    src = fleet.scenario.source  # what the agents load, the same as this process did
    shipped = src in list_scenarios()
    legs = [g for g in result.legs if g.setup is not None]
    out = []
    for k, leg in enumerate(legs, 1):
        sc = leg.setup.sc
        sets = override_texts(sc.to_dict(), fleet.scenario.to_dict())
        args = scenario_argv(src if shipped else None, None if shipped else src, sets)
        variant = fleet.variant if fleet.scheme == "online" else "thesis"
        pair = f"{pair_prefix}{k}"
        t0 = time.perf_counter()
        opts = RunOptions(clock="sim", pair=pair, agent_args=args)
        T, summary = run_distributed(setup(sc, fleet.scheme, variant=variant), opts)
        failure = getattr(summary, "failure", None)
        differ = _equal(leg, T) if failure is None else []
        rec = {"task": leg.task, "base": leg.base, "arm": leg.arm, "pair": pair,
               "equal": failure is None and not differ, "differ": differ,
               "run_s": round(time.perf_counter() - t0, 3), "failure": failure}  # fmt: skip
        out.append(rec)
        verdict = "the same trajectory, bit for bit" if rec["equal"] else (
            f"failed: {failure}" if failure else f"differs in {', '.join(differ)}")  # fmt: skip
        say(f"over agents {k}/{len(legs)}: {leg.task} ({leg.base} and {leg.arm}, pair {pair}): "
            f"{verdict} ({rec['run_s']:.1f} s)")  # fmt: skip
    return out
