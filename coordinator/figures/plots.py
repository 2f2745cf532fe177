"""Figures of a run, after the thesis's figures 6.6–6.14: arm errors, H, Cartesian and
joint-space errors, base errors with the switching instant, a top view of both robots'
paths. Matplotlib, Agg backend, PNG. (Both robots in 3D:
:mod:`coordinator.figures.scene_images`.)"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from common.arm.model import ArmModel
from coordinator.figures.style import positive, pyplot, save_figure

__all__ = ["write_plots"]


def _mark_switch(ax, t_switch, legend: bool = True):
    if t_switch is not None:
        ax.axvline(t_switch, color="tab:red", ls="--", lw=1,
                   label=f"switch t = {t_switch:.2f} s" if legend else None)  # fmt: skip


def _vehicle(ax, pose, color, label, size=0.25):
    """A vehicle outline (rectangle with a heading notch) at ``pose``."""
    x, y, th = pose
    L, W = size, 0.6 * size
    body = np.array(
        [
            [-L / 2, -W / 2],
            [L / 2, -W / 2],
            [L / 2 + L / 4, 0],
            [L / 2, W / 2],
            [-L / 2, W / 2],
            [-L / 2, -W / 2],
        ]
    )
    c, s = math.cos(th), math.sin(th)
    pts = body @ np.array([[c, s], [-s, c]]) + [x, y]
    ax.fill(pts[:, 0], pts[:, 1], color=color, alpha=0.35, label=label)
    ax.plot(pts[:, 0], pts[:, 1], color=color, lw=1)


def _title(summary, sc=None) -> str:
    """Which run a figure is of: the scheme with its law (offline) or variant (online),
    and what it ran under (plant, network mode, sensing, faults, estimator)."""
    from common.io.output import conditions

    head = (f"online scheme ({summary.variant} variant)" if summary.scheme == "online"
            else f"offline scheme, arm law {summary.arm_law}")  # fmt: skip
    rest = conditions(summary, sc).split(", ")[1:]
    return head + (f"\n{', '.join(rest)}" if rest else "")


def _arm_points(arm: ArmModel, q) -> np.ndarray:
    return np.array([M[:3, 3] for M in arm.all_joint_frames(q)])


class _Run(NamedTuple):
    """What the figures of one run are drawn from."""

    traj: object  # Trajectory
    summary: object  # RunSummary
    ts: float | None  # the switching instant
    arm: ArmModel
    goal: object
    b: float | None
    plan_history: object
    sc: object = None  # the scenario (the conditions in the titles)


def figures_of_run(out: Path, sc, traj, summary, plan_history=None) -> list[str]:
    """Every figure of one run — the plots and the scene's images — from what a run
    folder holds (the scenario, the trajectory, the summary, the planner's history)."""
    from common.assembly.factory import arm_from_scenario
    from coordinator.figures.scene_images import write_scene_images

    goal = np.asarray(summary.base.goal) if summary.base.goal is not None else None
    b = sc.online.b if summary.scheme == "online" else None
    # the scene's images on a thread of their own while the plots are drawn: MuJoCo's
    # rendering and Pillow's encoding leave the interpreter to matplotlib (measured here:
    # 2.4 s for both instead of 3.8 s one after the other)
    scene = _Beside(write_scene_images, out, sc, traj, summary)
    try:
        files = write_plots(out, traj, summary, arm_from_scenario(sc), goal, b, plan_history, sc)
        if summary.camera_frames:
            from coordinator.figures.compare import camera_figure

            ts = summary.rendezvous.t_switch
            files.append(str(camera_figure(summary.camera_frames, out, ts)))
    except BaseException:  # Ctrl-C, a failed plot: the images stop and leave no temporary
        scene.stop()
        raise
    return files + scene.result()


class _Beside:
    """``fn(*args, cancel=event)`` on a thread of its own; :meth:`result` joins it and
    returns what it returned, or raises what it raised; :meth:`stop` asks it to stop and
    waits until it has (a daemon thread ended by the interpreter's exit would leave its
    temporary file behind: ``.scene.gif.*.tmp`` after a Ctrl-C)."""

    def __init__(self, fn, *args):
        import threading

        self._out, self._exc = None, None
        self.cancel = threading.Event()
        # its own "done", not Thread.join: an interrupted join marks the thread stopped
        # while it still runs (CPython 3.11's _wait_for_tstate_lock releases its lock)
        self._done = threading.Event()

        def run():
            try:
                self._out = fn(*args, cancel=self.cancel)
            except BaseException as exc:  # handed to the caller in result()
                self._exc = exc
            finally:
                self._done.set()

        self._thread = threading.Thread(target=run, name=fn.__name__, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self.cancel.set()
        while not self._done.is_set():
            try:
                self._done.wait()
            except KeyboardInterrupt:  # a second Ctrl-C: still wait for its clean-up
                continue

    def result(self):
        try:
            self._done.wait()
        except BaseException:
            self.stop()
            raise
        if self._exc is not None:
            raise self._exc
        return self._out


def write_plots(
    out: Path, traj, summary, arm: ArmModel, goal=None, b=None, plan_history=None, sc=None
) -> list[str]:
    """Write the run's figures into ``out``; returns their paths. ``traj``: the
    :class:`~common.sim.recorder.Trajectory`; ``summary``: the
    :class:`~common.sim.summary.RunSummary`; ``goal``: the offline base goal pose; ``b``: the
    online tracking offset; ``plan_history``: the offline planner's
    :class:`~common.planning.plan.PlanHistory` (for ``plan.png``)."""
    plt = pyplot()
    ts = summary.rendezvous.t_switch
    files = []

    def save(fig, name):
        p = out / name
        fig.tight_layout()
        save_figure(fig, p)
        plt.close(fig)
        files.append(str(p))

    r = _Run(traj, summary, ts, arm, goal, b, plan_history, sc)
    for figure in (_arm_errors, _arm_cartesian, _base_errors, _plan, _top_view):
        figure(plt, save, r)
    return files


def _arm_errors(plt, save, r: _Run) -> None:
    """Arm task errors and H (figs. 6.6, 6.7, 6.10, 6.13)."""
    traj, summary, ts = r.traj, r.summary, r.ts
    t = r.traj.t
    fig, axs = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    axs[0].plot(t, traj.z_error, color="tab:blue")
    axs[0].set_ylabel(r"z error $z_d(t) - z_e$ (m)")
    axs[1].plot(t, traj.phi_error, color="tab:orange")
    axs[1].set_ylabel(r"$\varphi$ error $\varphi_d - \varphi$ (rad)")
    axs[2].plot(t, traj.H, color="tab:green")
    axs[2].set_ylabel(r"$H = \mu(q)$")
    axs[2].set_xlabel("t (s)")
    for ax in axs:
        ax.grid(True, alpha=0.4)
        _mark_switch(ax, ts)
    axs[0].set_title(_title(summary, r.sc))
    if ts is not None:
        axs[0].legend(loc="best", fontsize=8)
    save(fig, "arm_errors.png")


def _arm_cartesian(plt, save, r: _Run) -> None:
    """The end effector's Cartesian path: x, y and z against time, with their targets
    (offline: the planned p_f; both: the handover height z_d), and below it ‖qf − q‖
    (offline) or ‖q̇‖ (online)."""
    traj, summary, ts, goal = r.traj, r.summary, r.ts, r.goal
    t, pe = traj.t, traj.p_e
    fig, axs = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    colors = ("tab:blue", "tab:green", "tab:red")
    pf = np.array(summary.plan["p_f"]) if goal is not None else None
    for k, (name, color) in enumerate(zip(("x", "y", "z"), colors, strict=True)):
        axs[0].plot(t, pe[:, k], color=color, label=f"${name}_e$")
        if pf is not None:
            axs[0].axhline(pf[k], color=color, ls="--", lw=0.9, alpha=0.7,
                           label=f"${name}_f$ (planned)")  # fmt: skip
    if pf is None:
        axs[0].axhline(r.sc.task.z_f, color="tab:red", ls="--", lw=0.9, alpha=0.7,
                       label="$z_d$ (handover height)")  # fmt: skip
    axs[0].set_ylabel("end-effector position (m)")
    axs[0].set_title(_title(summary, r.sc))
    if goal is not None:
        q_f = np.array(summary.plan["q_f"])
        axs[1].plot(t, np.linalg.norm(traj.q - q_f, axis=1), color="tab:purple")
        axs[1].set_ylabel(r"$\|q_f - q\|$ (rad)")
    else:
        axs[1].plot(t, np.linalg.norm(traj.qdot, axis=1), color="tab:purple")
        axs[1].set_ylabel(r"$\|\dot q\|$ (rad/s)")
    axs[1].set_xlabel("t (s)")
    for ax in axs:
        ax.grid(True, alpha=0.4)
        _mark_switch(ax, ts)
    axs[0].legend(fontsize=8, ncol=2)
    save(fig, "arm_cartesian.png")


def _base_errors(plt, save, r: _Run) -> None:
    """Base errors: xy distance to target and heading error (figs. 6.8, 6.11, 6.14)."""
    traj, ts, goal, b = r.traj, r.ts, r.goal, r.b
    pe, base = r.traj.p_e, r.traj.base
    t = r.traj.t
    if goal is not None:
        dxy = np.linalg.norm(base[:, :2] - np.asarray(goal[:2]), axis=1)
        dth = np.angle(np.exp(1j * (np.asarray(goal[2]) - base[:, 2])))
        lab = "distance to goal pose"
    else:
        dxy = np.linalg.norm(base[:, :2] - pe[:, :2], axis=1)
        th_d = np.arctan2(traj.a_e[:, 1], traj.a_e[:, 0])
        dth = np.angle(np.exp(1j * (th_d - base[:, 2])))
        lab = "distance to end effector (xy)"
    fig, axs = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    axs[0].plot(t, positive(dxy), color="tab:blue", label=lab)
    if b is not None:
        axs[0].axhline(b, color="grey", ls=":", lw=1, label=f"b = {b * 1e3:.0f} mm")
    axs[0].set_yscale("log")
    axs[0].set_ylabel("base xy error (m)")
    # one continuous curve (the base turns through ±π on its way: wrapped, the error
    # jumped by 2π there and looked like two jumps), its final value in (−π, π]
    dth = np.unwrap(dth)
    dth -= 2 * np.pi * np.round(dth[-1] / (2 * np.pi))
    axs[1].plot(t, dth, color="tab:orange")
    axs[1].set_ylabel(r"heading error $\theta_d - \theta_m$ (rad)")
    axs[0].set_title(_title(r.summary, r.sc))
    axs[1].set_xlabel("t (s)")
    for ax in axs:
        ax.grid(True, alpha=0.4)
        _mark_switch(ax, ts)
    axs[0].legend(fontsize=8)  # after the switch line: it is in the legend
    save(fig, "base_errors.png")


def _plan(plt, save, r: _Run) -> None:
    """The planner's run (fig. 6.6): constraint errors and H over iteration time."""
    summary, plan_history = r.summary, r.plan_history
    plan = summary.plan
    if plan is not None and plan_history is not None:
        h = plan_history
        it_t = np.arange(h.H.size) * plan.get("alpha", 1.0)
        fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        axs[0].plot(it_t, h.z_error)
        axs[0].set_ylabel("z error (m)")
        axs[1].plot(it_t, h.phi_error, color="tab:orange")
        axs[1].set_ylabel(r"$\varphi$ error (rad)")
        axs[2].plot(it_t, h.H, color="tab:green")
        axs[2].set_ylabel("H")
        axs[2].set_xlabel("iteration × α (s)")
        axs[0].set_title(f"planner: {plan['method']} ({plan.get('termination', '')})")
        for ax in axs:
            ax.grid(True, alpha=0.4)
        save(fig, "plan.png")


def _top_view(plt, save, r: _Run) -> None:
    """Top view; online, an inset zoomed on the meeting with the switch instant and the
    point the robots agree on."""
    traj, arm, goal = r.traj, r.arm, r.goal
    pe, base = r.traj.p_e, r.traj.base
    if goal is None:  # online: the whole run beside a window on the meeting
        fig, (ax, zoom) = plt.subplots(1, 2, figsize=(13, 6.5), width_ratios=(1.4, 1))
    else:
        fig, ax = plt.subplots(figsize=(7, 7))
    route = r.summary.route
    if route is not None:  # the path planned around the obstacles, below what it drove
        P = np.asarray(route["path"])
        ax.plot(P[:, 0], P[:, 1], color="tab:purple", lw=2.5, ls="--", alpha=0.7,
                label=(f"planned route ({route['space']}, {route['length_m']:.2f} m)"
                       if "plans" not in route else f"first of {route['plans']} routes "
                       f"planned ({route['space']}, {route['length_m']:.2f} m)"))  # fmt: skip
    ax.plot(base[:, 0], base[:, 1], color="tab:blue", lw=1.5, label="base path")
    ax.plot(pe[:, 0], pe[:, 1], color="tab:orange", lw=1.5, label="end-effector path (xy)")
    _vehicle(ax, base[0], "tab:blue", "vehicle at start")
    _vehicle(ax, base[-1], "tab:green", "vehicle at end")
    for q, style, name in ((traj.q[0], ":", "arm at start"), (traj.q[-1], "-", "arm at end")):
        P = _arm_points(arm, q)
        ax.plot(
            P[:, 0], P[:, 1], "k" + style, marker="o", ms=3, lw=1.2, label=name + " (projection)"
        )
    if goal is not None:
        ax.plot(goal[0], goal[1], "r*", ms=12, label="planned meeting point")
    _obstacles(ax, r)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"top view — {_title(r.summary, r.sc)}")
    if goal is None:
        _meeting(zoom, r)
    save(fig, "top_view.png")


def _obstacles(ax, r: _Run) -> None:
    """The scenario's obstacles as their footprints, each named with its clearance."""
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.transforms import Affine2D

    tables = r.sc.get("obstacles") if r.sc is not None else None
    for k, ob in enumerate(tables or ()):
        (x, y, yaw), size = ob["pose"], ob["size"]
        label = "obstacle" if k == 0 else None
        if ob["shape"] == "box":
            turn = Affine2D().rotate_around(x, y, yaw) + ax.transData
            patch = Rectangle((x - size[0] / 2, y - size[1] / 2), size[0], size[1], label=label,
                              transform=turn)  # fmt: skip
        else:
            patch = Circle((x, y), size[0], label=label)
        patch.set(facecolor="0.6", edgecolor="0.2", alpha=0.6, hatch="//")
        ax.add_patch(patch)
        c = (r.summary.clearance or {}).get(ob["name"])
        text = ob["name"] if c is None else f"{ob['name']}\nbase {c['base_m'] * 1e3:.0f} mm"
        ax.annotate(text, (x, y), ha="center", va="center", fontsize=7)


def _meeting(inset, r: _Run) -> None:
    """A 6 cm window on where the base meets the end effector: both paths' ends, the
    base's pose at the switch and the end effector's xy then (the improved variant's
    agreed meeting point)."""
    pe, base, t = r.traj.p_e, r.traj.base, r.traj.t
    centre = pe[-1, :2]
    inset.plot(base[:, 0], base[:, 1], color="tab:blue", lw=1.2, label="base path")
    inset.plot(pe[:, 0], pe[:, 1], color="tab:orange", lw=1.2, label="end-effector path (xy)")
    # hollow markers, the larger ones below: coinciding points stay visible
    if r.ts is not None:
        i = min(round(r.ts / (t[1] - t[0])), len(t) - 1)
        agreed = "agreed point" if r.summary.variant == "improved" else "end effector at switch"
        inset.plot(*pe[i, :2], "*", color="tab:red", ms=16, mfc="none", mew=1.4, label=agreed,
                   zorder=3)  # fmt: skip
        inset.plot(*base[i, :2], "v", color="tab:red", ms=9, mfc="none", mew=1.4,
                   label=f"base at switch ({r.ts:.2f} s)", zorder=4)  # fmt: skip
    inset.plot(*pe[-1, :2], "s", color="tab:orange", ms=11, mfc="none", mew=1.6,
               label="end effector at end", zorder=5)  # fmt: skip
    inset.plot(*base[-1, :2], "o", color="tab:green", ms=6, label="base at end", zorder=6)
    inset.set_xlim(centre[0] - 0.03, centre[0] + 0.03)
    inset.set_ylim(centre[1] - 0.03, centre[1] + 0.03)
    inset.set_aspect("equal")
    inset.grid(True, alpha=0.3)
    inset.set_xlabel("x (m)")
    inset.set_ylabel("y (m)")
    inset.legend(fontsize=8, loc="upper right")
    inset.set_title("the meeting (a 6 cm window)")
