"""A run judged against the scenario's obstacles (``[[obstacles]]``): the closest approach
of the base's body and of the arm's links to each obstacle over every recorded tick
(:class:`~common.world.clearance.Clearance`), and whether a robot came closer than
``success.clearance`` — a run that touched an obstacle is not met, whatever its end.

The robots do not yet drive around obstacles: this is what measures whether they did.
"""

from __future__ import annotations

import numpy as np

from common.control.run import Setup
from common.sim.recorder import Trajectory

__all__ = ["arm_posture", "clearance_of", "judge_clearance"]


def clearance_of(sc):
    """``(obstacles, Clearance)`` of scenario ``sc``'s obstacles, the base's body the box
    the scene builds it in (chassis, nose and wheels, from the floor up)."""
    from common.sim.scene import diff_drive_footprint
    from common.world.clearance import Clearance
    from common.world.obstacles import obstacles_from

    obstacles = obstacles_from(sc.get("obstacles"))
    half, at = diff_drive_footprint(float(sc.base.wheel_radius), float(sc.base.track))
    return obstacles, Clearance(obstacles, half, at)


def arm_posture(arm, q, p_e) -> np.ndarray:
    """The points the arm's capsules join at ``q``: its joint origins, then the end
    effector ``p_e`` (world, m)."""
    return np.vstack((arm.joint_points(np.asarray(q, float))[0], p_e))


def judge_clearance(st: Setup, T: Trajectory) -> tuple[dict | None, list[str]]:
    """The clearance report of trajectory ``T`` and the verdicts it fails.

    Args:
        st: the run's set-up (its scenario's ``obstacles`` and ``success.clearance``).
        T: the recorded rows.

    Returns:
        ``(report, why_not)``: ``report`` None without obstacles, else by obstacle name
        ``{"base_m", "base_t", "arm_m", "arm_t"}`` — each robot's smallest signed distance
        (m, negative: it overlapped) and when (s); ``why_not`` one phrase per robot and
        obstacle it came closer to than ``success.clearance``.
    """
    tables = st.sc.get("obstacles")
    if not tables:
        return None, []
    obstacles, c = clearance_of(st.sc)
    base = np.array([c.base(p) for p in T.base])
    arm = np.array([c.arm(arm_posture(st.arm, q, p)) for q, p in zip(T.q, T.p_e, strict=True)])
    margin = float(st.sc.success.clearance)
    report, why = {}, []
    for k, ob in enumerate(obstacles):
        entry = {}
        for robot, d in (("base", base[:, k]), ("arm", arm[:, k])):
            i = int(np.argmin(d))
            entry[f"{robot}_m"], entry[f"{robot}_t"] = float(d[i]), float(T.t[i])
            if d[i] < 0.0:
                why.append(f"the {robot} ran into obstacle {ob.name!r} at t = {T.t[i]:.2f} s "
                           f"({-d[i] * 1e3:.0f} mm deep)")  # fmt: skip
            elif d[i] < margin:
                why.append(f"the {robot} came within {d[i] * 1e3:.0f} mm of obstacle "
                           f"{ob.name!r} at t = {T.t[i]:.2f} s (success.clearance "
                           f"{margin * 1e3:.0f} mm)")  # fmt: skip
        report[ob.name] = entry
    return report, why
