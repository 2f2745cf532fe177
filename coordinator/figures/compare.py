"""Figures across time beyond one run's plots: the same signals of several saved runs
overlaid with a legend naming each (``rendezvous compare``), and what the base's cameras
saw in a camera run (``camera.png``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coordinator.figures.style import positive, pyplot, save_figure

__all__ = ["camera_figure", "compare_figure", "target_distance"]


def target_distance(run) -> np.ndarray:
    """Per tick, the base's xy distance to its target: online, to the end effector beyond
    the offset b; offline, to the planned goal."""
    T, s = run.trajectory, run.summary
    if s.scheme == "online":
        b = float(run.scenario.online.b)
        return np.abs(np.hypot(T.base[:, 0] - T.p_e[:, 0], T.base[:, 1] - T.p_e[:, 1]) - b)
    g = np.asarray(s.base.goal, float)
    return np.hypot(T.base[:, 0] - g[0], T.base[:, 1] - g[1])


_SIGNALS = (
    ("|z error| (m)", lambda r: positive(r.trajectory.z_error), True),
    (r"|$\varphi$ error| (rad)", lambda r: positive(r.trajectory.phi_error), True),
    (r"$H = \mu(q)$", lambda r: r.trajectory.H, False),
    ("base to target, xy (m)", lambda r: positive(target_distance(r)), True),
    ("base v (m/s)", lambda r: r.trajectory.v, False),
    (r"base $\omega$ (rad/s)", lambda r: r.trajectory.omega, False),
)


def compare_figure(runs: list, out: Path) -> Path:
    """``compare.png`` in ``out``: every signal of every run on one time axis, each run
    in its own colour, its switch (online) a dashed line of that colour."""
    plt = pyplot()
    fig, axs = plt.subplots(3, 2, figsize=(11, 8.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    sideways = False
    for k, run in enumerate(runs):
        c = colors[k % len(colors)]
        ts = run.summary.rendezvous.t_switch
        for ax, (_, signal, _) in zip(axs.flat, _SIGNALS, strict=True):
            ax.plot(
                run.trajectory.t,
                signal(run),
                color=c,
                lw=1.2,
                label=run.label if ax is axs.flat[0] else None,
            )
            if ts is not None:
                ax.axvline(ts, color=c, ls="--", lw=0.9)
        vy = getattr(run.trajectory, "vy", None)
        if vy is not None and np.any(vy):  # a base that moves sideways: its vy dotted
            axs.flat[4].plot(run.trajectory.t, vy, color=c, lw=1.2, ls=":")
            sideways = True
    for ax, (name, _, log) in zip(axs.flat, _SIGNALS, strict=True):
        ax.set_ylabel(name + ("; vy dotted" if ax is axs.flat[4] and sideways else ""))
        ax.grid(True, alpha=0.4)
        if log:
            ax.set_yscale("log")
    for ax in axs[-1]:
        ax.set_xlabel("t (s)")
    rows = (len(runs) + 1) // 2
    fig.suptitle("comparison (dashed: each run's phase switch)", y=0.99, fontsize=11)
    fig.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, 0.965),
        ncol=min(len(runs), 2),
        fontsize=9,
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.985 - 0.03 * rows))
    path = Path(out) / "compare.png"
    save_figure(fig, path)
    plt.close(fig)
    return path


def camera_figure(frames: list, out: Path, t_switch=None) -> Path:
    """``camera.png``: what the base's cameras saw — each frame detected or not (by
    camera), the error of the position the view used and of the approach axis (near
    fixes) against the ground truth, and the range to the cube."""
    plt = pyplot()
    t = np.array([f[0] for f in frames])
    seen = np.array([f[2] for f in frames])
    cams = sorted({f[1] for f in frames})
    fig, axs = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for k, name in enumerate(cams):
        mine = np.array([f[1] == name for f in frames])
        axs[0].plot(
            t[mine & seen],
            np.full((mine & seen).sum(), k),
            "|",
            color="tab:green",
            ms=12,
            label="detected" if k == 0 else None,
        )
        axs[0].plot(
            t[mine & ~seen],
            np.full((mine & ~seen).sum(), k),
            "|",
            color="tab:red",
            ms=12,
            label="no detection" if k == 0 else None,
        )
    axs[0].set_yticks(range(len(cams)), cams)
    axs[0].set_ylim(-0.6, len(cams) - 0.4)
    axs[0].legend(loc="upper left", fontsize=8, ncol=2)
    axs[0].set_title(f"the base's cameras: {seen.mean():.0%} of {len(frames)} frames detected")
    perr = np.array([np.nan if f[4] is None else f[4] for f in frames])
    aerr = np.array([np.nan if f[5] is None else f[5] for f in frames])
    axs[1].semilogy(t, positive(perr), ".", ms=3, color="tab:blue")
    axs[1].set_ylabel("position error (m)")
    axs[2].semilogy(t, positive(aerr), ".", ms=3, color="tab:orange")
    axs[2].set_ylabel("approach axis\nerror (deg)")
    for name, color in zip(cams, ("tab:purple", "tab:gray", "tab:brown"), strict=False):
        mine = [f for f in frames if f[1] == name]
        axs[3].plot([f[0] for f in mine], [f[6] for f in mine], color=color, label=name)
    axs[3].set_ylabel("range to the cube (m)")
    axs[3].set_xlabel("t (s)")
    for k, ax in enumerate(axs):
        ax.grid(True, alpha=0.4)
        if t_switch is not None:  # named in the last panel's legend
            name = f"switch t = {t_switch:.2f} s" if k == len(axs) - 1 else None
            ax.axvline(t_switch, color="tab:red", ls="--", lw=1, label=name)
    axs[3].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path = Path(out) / "camera.png"
    save_figure(fig, path)
    plt.close(fig)
    return path
