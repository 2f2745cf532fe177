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

__all__ = ["arm_posture", "clearance_of", "judge_clearance", "judge_limits", "judge_robots"]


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
    return np.vstack((arm.joint_origins(np.asarray(q, float)), p_e))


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


def _peak(frac: np.ndarray, t: np.ndarray, joints) -> dict:
    """The largest entry of ``frac`` (ticks × joints): its value, joint (1-based, the
    URDF's numbering) and time."""
    i, j = np.unravel_index(int(np.argmax(frac)), frac.shape)
    return {"fraction": float(frac[i, j]), "joint": int(joints[j]), "t": float(t[i])}


def judge_limits(st: Setup, T: Trajectory) -> tuple[dict, list[str]]:
    """The arm's motion against its limits: each active joint's position (the URDF's
    range, 1 at either end), velocity as the driver applied it (the URDF's limit, not the
    driver's ``safety.qdot_scale`` envelope) and acceleration (``success.qddot_max``; the
    packaged URDF gives none) as fractions, and the verdicts they fail when
    ``success.limits`` holds them to it.

    Returns:
        ``(report, why_not)``: ``report`` ``{"position", "velocity"[, "acceleration"]}``,
        each the largest fraction with its joint and time, and ``"qddot_peak"`` (rad/s²,
        from rest at the start: the arm stands before its first command).
    """
    arm, ok = st.arm, st.sc.success
    idx, joints = arm.idx, arm.idx + 1
    t = T.t[:-1]  # the last row is the state after the last command
    q = T.q[:-1, idx]
    mid, half = 0.5 * (arm.upper + arm.lower), 0.5 * (arm.upper - arm.lower)
    qd = (T.qdot_applied if T.qdot_applied is not None else T.qdot)[:-1, idx]
    dt = float(T.t[1] - T.t[0]) if len(T.t) > 1 else 1.0
    qdd = np.abs(np.diff(np.vstack((np.zeros(len(idx)), qd)), axis=0)) / dt
    report = {
        "position": _peak(np.abs(q - mid) / half, t, joints),
        "velocity": _peak(np.abs(qd) / arm.velocity_limit, t, joints),
        "qddot_peak": float(qdd.max()),
    }
    if ok.qddot_max > 0.0:
        report["acceleration"] = _peak(qdd / ok.qddot_max, t, joints)
    why = []
    for kind in ("position", "velocity", "acceleration"):
        peak = report.get(kind)
        if ok.limits and peak is not None and peak["fraction"] > 1.0 + 1e-9:
            why.append(f"joint {peak['joint']}'s {kind} reached {peak['fraction']:.2f}× its "
                       f"limit at t = {peak['t']:.2f} s (success.limits)")  # fmt: skip
    return report, why


def _lower_bounds(c, poses: np.ndarray, postures: np.ndarray, h: float = 0.05) -> np.ndarray:
    """Lower bounds of the chassis–arm distance at each sample (numpy, no coal): points
    every ≤ ``h`` along the arm's segments against the chassis box (the exact distance of
    a point to a box), less half the spacing and the capsules' radius. Where the distance
    is ≥ 0 the bound is below it; where the two overlap the bound is negative (an
    overlap's depth it does not bound).

    Args:
        c: the :class:`~common.world.clearance.Clearance`; poses: the base's poses (n × 3);
        postures: the arm's points (n × m × 3); h: the spacing (m).
    """
    a, b = postures[:, :-1], postures[:, 1:]
    k = max(1, int(np.ceil(np.linalg.norm(b - a, axis=2).max() / h)))
    s = (np.arange(k + 1) / k)[None, None, :, None]
    pts = (a[:, :, None] + s * (b - a)[:, :, None]).reshape(len(poses), -1, 3)
    cs, sn = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    dx, dy = pts[..., 0] - poses[:, 0:1], pts[..., 1] - poses[:, 1:2]
    local = np.stack((cs * dx + sn * dy, -sn * dx + cs * dy, pts[..., 2]), axis=-1) - c.chassis_at
    out = np.maximum(np.abs(local) - c.chassis_half, 0.0)
    spacing = float(np.linalg.norm(b - a, axis=2).max()) / k
    return np.linalg.norm(out, axis=-1).min(axis=1) - 0.5 * spacing - c.radius


def judge_robots(st: Setup, T: Trajectory, every: int = 5) -> tuple[dict | None, list[str]]:
    """How close the arm's links came to the base's body over the run (coal: the chassis
    box against the arm's capsules), sampled every ``every`` ticks — coal only where a
    cheap lower bound could beat the closest found — and exact around the closest sample;
    overlapping is not met when ``success.robots`` holds.

    Returns:
        ``(report, why_not)``: ``{"min_m", "t"}`` (None for an empty trajectory).
    """
    if len(T) < 1:
        return None, []
    _, c = clearance_of(st.sc)

    def posture(i: int):
        return arm_posture(st.arm, T.q[i], T.p_e[i])

    ticks = np.arange(0, len(T), every)
    lower = _lower_bounds(c, np.asarray(T.base)[ticks], np.array([posture(i) for i in ticks]))
    best, k, last = np.inf, 0, None
    state = np.hstack((np.asarray(T.q)[ticks], np.asarray(T.base)[ticks]))
    for j in np.argsort(lower, kind="stable"):
        if lower[j] >= max(best, 0.0):
            break  # no later sample can come closer (an overlap has a negative bound)
        if last is not None and np.abs(state[j] - state[last]).max() < 1e-6:
            continue  # the robots at rest: the distance of the sample before (to < 1 µm)
        last = j
        d = c.robots(T.base[ticks[j]], posture(ticks[j]))
        if d < best:
            best, k = d, int(ticks[j])
    for i in range(max(0, k - every + 1), min(len(T), k + every)):
        d = c.robots(T.base[i], posture(i))
        if d < best:
            best, k = d, i
    why = []
    if best < 0.0 and st.sc.success.robots:
        why.append(f"the arm ran into the base at t = {T.t[k]:.2f} s ({-best * 1e3:.0f} mm deep)")
    return {"min_m": float(best), "t": float(T.t[k])}, why
