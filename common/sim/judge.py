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

__all__ = ["clearance_of", "judge_clearance", "judge_limits", "judge_robots"]


def clearance_of(sc, arm=None):
    """``(obstacles, Clearance)`` of scenario ``sc``'s obstacles, the base's body the box
    the scene builds it in (chassis, nose and wheels, from the floor up), the arm's the
    collision geometry of ``arm``'s URDF (None: the base's distances only)."""
    from common.sim.scene import diff_drive_footprint
    from common.world.clearance import Clearance
    from common.world.obstacles import obstacles_from

    obstacles = obstacles_from(sc.get("obstacles"))
    half, at = diff_drive_footprint(float(sc.base.wheel_radius), float(sc.base.track))
    return obstacles, Clearance(obstacles, half, at, arm)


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
    obstacles, c = clearance_of(st.sc, st.arm)
    base = np.array([c.base(p) for p in T.base])
    arm = np.array([c.arm(q) for q in T.q])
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


def _lower_bounds(c, poses: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Lower bounds of the chassis–arm distance at each sample (numpy, no coal): the
    distance of each collision object's bounding sphere to the chassis box. Where the
    distance is ≥ 0 the bound is below it; where the two overlap the bound is negative
    (an overlap's depth it does not bound).

    Args:
        c: the :class:`~common.world.clearance.Clearance`; poses: the base's poses (n × 3);
        centres: the arm's objects' placements at each sample (n × k × 3).
    """
    cs, sn = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    dx, dy = centres[..., 0] - poses[:, 0:1], centres[..., 1] - poses[:, 1:2]
    local = np.stack((cs * dx + sn * dy, -sn * dx + cs * dy, centres[..., 2]), axis=-1)
    out = np.maximum(np.abs(local - c.chassis_at) - c.chassis_half, 0.0)
    return (np.linalg.norm(out, axis=-1) - c.geometry.bound).min(axis=1)


def _self_bounds(g, centres: np.ndarray) -> np.ndarray:
    """Lower bounds of the arm's own clearance at each sample: each pair's bounding
    spheres' distance (n)."""
    a, b = np.array(g.pairs).T
    gap = np.linalg.norm(centres[:, a] - centres[:, b], axis=-1) - g.bound[a] - g.bound[b]
    return gap.min(axis=1)


def _closest(lower: np.ndarray, ticks: np.ndarray, state: np.ndarray, exact, n: int, every: int):
    """The smallest of ``exact(i)`` over ticks ``0 … n−1``: exact at the sampled ``ticks``
    in the order of their lower bounds until no bound can beat the closest found (robots
    at rest share the sample before's), then at every tick around it. ``(best, tick)``."""
    best, k, last = np.inf, 0, None
    for j in np.argsort(lower, kind="stable"):
        if lower[j] >= max(best, 0.0):
            break  # no later sample can come closer (an overlap has a negative bound)
        if last is not None and np.abs(state[j] - state[last]).max() < 1e-6:
            continue  # the robots at rest: the distance of the sample before (to < 1 µm)
        last = j
        d = exact(int(ticks[j]))
        if d < best:
            best, k = d, int(ticks[j])
    for i in range(max(0, k - every + 1), min(n, k + every)):
        d = exact(i)
        if d < best:
            best, k = d, i
    return best, k


def judge_robots(st: Setup, T: Trajectory, every: int = 5) -> tuple[dict | None, list[str]]:
    """How close the arm came to the base's body and to itself over the run (coal: the
    chassis box and the arm's links, the URDF's collision geometry), sampled every
    ``every`` ticks — coal only where a cheap lower bound could beat the closest found —
    and exact around the closest sample; overlapping is not met when ``success.robots``
    holds.

    Returns:
        ``(report, why_not)``: ``{"min_m", "t", "self_m", "self_t", "self_links"}`` (None
        for an empty trajectory or an arm whose URDF has no collision geometry).
    """
    from common.world.arm_geometry import NoCollisionGeometryError

    if len(T) < 1:
        return None, []
    try:
        _, c = clearance_of(st.sc, st.arm)
    except NoCollisionGeometryError:
        return None, []  # a URDF without collision geometry: not judged (robots null)
    g = c.geometry
    ticks = np.arange(0, len(T), every)
    q, base = np.asarray(T.q), np.asarray(T.base)
    centres = np.array([g.centres(q[i]) for i in ticks])
    state = np.hstack((q[ticks], base[ticks]))
    best, k = _closest(_lower_bounds(c, base[ticks], centres), ticks, state,
                       lambda i: c.robots(base[i], q[i]), len(T), every)  # fmt: skip
    own, s = _closest(_self_bounds(g, centres), ticks, q[ticks],
                      lambda i: g.self_clearance(q[i])[0], len(T), every)  # fmt: skip
    links = g.self_clearance(q[s])[1]
    why = []
    if best < 0.0 and st.sc.success.robots:
        why.append(f"the arm ran into the base at t = {T.t[k]:.2f} s ({-best * 1e3:.0f} mm deep)")
    if own < 0.0 and st.sc.success.robots:
        why.append(f"the arm ran into itself ({links[0]} and {links[1]}) at t = {T.t[s]:.2f} s "
                   f"({-own * 1e3:.0f} mm deep)")  # fmt: skip
    report = {"min_m": float(best), "t": float(T.t[k]), "self_m": float(own),
              "self_t": float(T.t[s]), "self_links": list(links) if links else []}  # fmt: skip
    return report, why
