"""The floor of a fleet run seen from above: the obstacles, the stations, each base's
track in its own colour from its place (○) to each hand-over (★, the task's name) and
back, where a base dropped out (✕)."""

from __future__ import annotations

import math

import numpy as np

from coordinator.figures.style import pyplot, save_figure

__all__ = ["fleet_figure"]


def _obstacle(ax, ob) -> None:
    from matplotlib.patches import Circle, Polygon

    x, y, yaw = ob["pose"]
    if ob["shape"] == "cylinder":
        ax.add_patch(Circle((x, y), ob["size"][0], color="0.55", zorder=1))
    else:
        hx, hy = 0.5 * ob["size"][0], 0.5 * ob["size"][1]
        c, s = math.cos(yaw), math.sin(yaw)
        corners = [(x + c * px - s * py, y + s * px + c * py)
                   for px, py in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]  # fmt: skip
        ax.add_patch(Polygon(corners, closed=True, color="0.55", zorder=1))
    ax.annotate(ob["name"], (x, y), ha="center", va="center", fontsize=7, color="white", zorder=2)


def fleet_figure(fleet, result, path) -> None:
    """``fleet``'s run ``result`` (:func:`~common.fleet.run.run_fleet`) as a PNG at
    ``path``."""
    from matplotlib.patches import Circle

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 6.0))
    for ob in fleet.obstacles:
        _obstacle(ax, ob)
    for arm in fleet.arms:
        x, y, yaw = arm.at
        ax.add_patch(Circle((x, y), arm.footprint, fill=False, lw=1.5, color="k", zorder=3))
        ax.annotate("", (x + 0.5 * math.cos(yaw), y + 0.5 * math.sin(yaw)), (x, y),
                    arrowprops={"arrowstyle": "->", "lw": 1.2}, zorder=3)  # fmt: skip
        ax.annotate(arm.name, (x, y - arm.footprint - 0.15), ha="center", fontsize=9, zorder=3)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    labelled: dict = {}  # a meeting place -> the labels written there (stacked, not overlaid)
    for k, base in enumerate(fleet.bases):
        colour = colours[k % len(colours)]
        legs = sorted((g for g in result.legs if g.base == base.name), key=lambda g: g.start_s)
        for g in legs:
            ls = "-" if g.setup is not None else ":"
            ax.plot(g.poses[:, 0], g.poses[:, 1], ls, color=colour, lw=1.4, zorder=4)
            if g.setup is not None and g.meet_i is not None and g.stopped is None:
                x, y = g.poses[g.meet_i][:2]
                ax.plot(x, y, "*", color=colour, ms=11, mec="k", mew=0.5, zorder=6)
                at = next((p for p in labelled if math.dist(p, (x, y)) < 0.3), (x, y))
                n = labelled[at] = labelled.get(at, -1) + 1
                ax.annotate(f"{g.task} ({g.start_s + g.meet_i * g.dt:.0f} s)", (x, y),
                            (8, 4 - 9 * n), textcoords="offset points", fontsize=7,
                            color=colour, zorder=6)  # fmt: skip
            if g.stopped == "its base dropped out":
                ax.plot(*g.poses[-1][:2], "x", color=colour, ms=10, mew=2.0, zorder=6)
        x, y, _ = base.start
        label = base.name + (f" (carries {base.carries})" if base.carries else "")
        ax.plot(x, y, "o", color=colour, ms=8, mfc="white", mew=2.0, zorder=5, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    done = len(result.done)
    gap = result.closest.get("gap_m")
    title = f"fleet {fleet.name}: {done}/{len(fleet.tasks)} hand-overs"
    if gap is not None:
        title += f", closest bases {gap:.3f} m apart"
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    ax.grid(True, lw=0.3, alpha=0.5)
    xs = np.concatenate([g.poses[:, 0] for g in result.legs] + [[a.at[0] for a in fleet.arms]])
    ys = np.concatenate([g.poses[:, 1] for g in result.legs] + [[a.at[1] for a in fleet.arms]])
    if len(xs):
        ax.set_xlim(xs.min() - 0.8, xs.max() + 0.8)
        ax.set_ylim(ys.min() - 0.8, ys.max() + 0.8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
