"""``rendezvous export RUN_DIR --rosbag2 OUT``: a run folder in another tool's format."""

from __future__ import annotations

import json
from pathlib import Path

from common.core.errors import ConfigError

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "export",
        help="export a run folder as a rosbag2 folder (ros2 bag play, rviz2, Foxglove)",
        description="Write a run folder (of 'simulate', 'run' or 'demo') as a rosbag2 folder "
        "with MCAP storage and a metadata.yaml holding each topic's type hash and offered "
        "QoS: joint states, /tf (the mount, every link, the base), odometry, the commands "
        "and robot_description, one message per tick, stamped at the run's clock "
        "(docs/ros2.md lists the topics). Needs the ros2 extra's rosbags (pure Python; no "
        "ROS install).",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the run folder")
    p.add_argument(
        "--rosbag2",
        type=Path,
        metavar="OUT",
        required=True,
        help="the rosbag2 folder to create (it must not exist)",
    )
    p.add_argument(
        "--start-time",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="the stamp of the run's t = 0, in seconds since the epoch (default 0)",
    )
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    import math

    from common.ros2.bag import export_rosbag2
    from coordinator.cli._common import Progress
    from coordinator.cli.report import print_table

    if not (math.isfinite(args.start_time) and 0 <= args.start_time < 2**31):
        raise ConfigError("--start-time must be seconds since the epoch, within 2038")
    progress = Progress("exporting", quiet=args.json)
    from common.assembly.factory import arm_from_scenario
    from common.assembly.saved import load_run
    from common.ros2 import require_rosbags

    require_rosbags()  # what to install, before the run is read
    saved = load_run(args.run_dir)
    info = export_rosbag2(saved, arm_from_scenario(saved.scenario), args.rosbag2,
                          round(args.start_time * 1e9), progress)  # fmt: skip
    progress.close()
    if args.json:
        print(json.dumps(info))
        return 0
    rows = [("rosbag2", info["path"]), ("ticks", str(info["ticks"]))]
    rows += [(name, f"{t['type']} × {t['count']}") for name, t in info["topics"].items()]
    print_table(rows)
    return 0
