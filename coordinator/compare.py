"""One figure that overlays the same signals of several saved runs — the arm's task
errors and H, the base's distance to its target, its speeds — with a legend naming
each run (``rendezvous compare``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coordinator.plots import _plt, _positive

__all__ = ["compare_figure", "target_distance"]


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
    ("|z error| (m)", lambda r: _positive(r.trajectory.z_error), True),
    (r"|$\varphi$ error| (rad)", lambda r: _positive(r.trajectory.phi_error), True),
    (r"$H = \mu(q)$", lambda r: r.trajectory.H, False),
    ("base to target, xy (m)", lambda r: _positive(target_distance(r)), True),
    ("base v (m/s)", lambda r: r.trajectory.v, False),
    (r"base $\omega$ (rad/s)", lambda r: r.trajectory.omega, False),
)


def compare_figure(runs: list, out: Path) -> Path:
    """``compare.png`` in ``out``: every signal of every run on one time axis, each run
    in its own colour, its switch (online) a dashed line of that colour."""
    plt = _plt()
    fig, axs = plt.subplots(3, 2, figsize=(11, 8.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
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
    for ax, (name, _, log) in zip(axs.flat, _SIGNALS, strict=True):
        ax.set_ylabel(name)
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
