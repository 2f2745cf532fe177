"""Whether a planned handover is collision-free: the base's body at the meeting pose and
the arm's posture ``q_f`` against the scenario's obstacles (``[[obstacles]]``), with the
margin ``success.clearance``. A handover into an obstacle is refused before the run
starts, in one line (:class:`~common.core.errors.InfeasibleError`, exit 1), nothing
written: the planners do not yet search around obstacles.
"""

from __future__ import annotations

import numpy as np

from common.core.errors import InfeasibleError

__all__ = ["check_handover_clear", "check_heading_window", "check_plan"]


def check_plan(sc, arm, plan) -> None:
    """Refuse a plan the scenario cannot use: a handover into an obstacle
    (:func:`check_handover_clear`) or outside ``task.heading_window``
    (:func:`check_heading_window`) — one line, before anything runs or is written."""
    check_handover_clear(sc, arm, plan)
    check_heading_window(sc, plan)


def check_handover_clear(sc, arm, plan) -> None:
    """Refuse a plan whose handover collides.

    Args:
        sc: the scenario (its ``obstacles``, ``base`` geometry, ``success.clearance``).
        arm: the run's :class:`~common.arm.model.ArmModel`.
        plan: the :class:`~common.planning.plan.PlanResult` (``q_f``, ``p_f``,
            ``base_goal``).

    Raises:
        InfeasibleError: the base's body or the arm at the meeting point comes closer to
            an obstacle than ``success.clearance``; the message names the robot, the
            obstacle, the point and the clearance.
    """
    tables = sc.get("obstacles")
    if not tables:
        return
    from common.sim.judge import clearance_of

    obstacles, c = clearance_of(sc, arm)
    goal = np.asarray(plan.base_goal, float)
    margin = float(sc.success.clearance)
    for robot, dist in (("base", c.base(goal)), ("arm", c.arm(plan.q_f))):
        for ob, d in zip(obstacles, dist, strict=True):
            if d < margin:
                where = "into" if d < 0.0 else f"within {d * 1e3:.0f} mm of"
                raise InfeasibleError(
                    f"the planned meeting point ({goal[0]:.2f}, {goal[1]:.2f}) puts the {robot} "
                    f"{where} obstacle {ob.name!r} (clearance {d * 1e3:.0f} mm, "
                    f"success.clearance {margin * 1e3:.0f} mm): no collision-free handover there"
                )


def check_heading_window(sc, plan) -> None:
    """Refuse a plan whose meeting pose's heading lies outside ``task.heading_window``.

    Raises:
        InfeasibleError: one line naming the heading and the window.
    """
    window = sc.task.heading_window
    if not window:
        return
    import math

    from common.arm.task import wrap_angle

    lo, hi = (float(w) for w in window)
    th = float(plan.base_goal[2])
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    if abs(wrap_angle(th - centre)) > half + 1e-9:
        raise InfeasibleError(
            f"the planned meeting pose's heading {th:.3f} rad ({math.degrees(th):.1f}°) is "
            f"outside task.heading_window [{lo:.3f}, {hi:.3f}] rad: no handover with the base "
            "heading so within the arm's reach at task.z_f and task.phi_d"
        )
