"""``rendezvous ros2 robot arm|base`` (simulated ROS 2 robots) and ``rendezvous ros2
bridge`` (a pair's run live on ROS 2); docs/ros2.md tells the whole ROS 2 side."""

from __future__ import annotations

import signal
import sys
import threading

from common.config.cliargs import add_scenario_args
from common.core.errors import ConfigError

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "ros2",
        help="ROS 2: simulated ROS 2 robots, and a pair's run live on ROS 2 (docs/ros2.md)",
        description="The ROS 2 side of rendezvous (needs the ros2 extra: pip install "
        "'rendezvous[ros2]'). The agents drive ROS 2 robots with 'rendezvous run --plant "
        "ros2'; 'ros2 robot' simulates such a robot, 'ros2 bridge' shows a pair's run in ROS "
        "tools. Every node joins ROS_DOMAIN_ID like any ROS 2 process.",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    r = verbs.add_parser(
        "robot",
        help="a simulated ROS 2 arm or base with the interfaces the agents drive",
        description="A ROS 2 node that behaves as the robot the agents drive with --plant "
        "ros2, like ros2_control's mock hardware: the arm reads std_msgs/msg/Float64MultiArray "
        "joint velocities on ros2.arm_command and publishes sensor_msgs/msg/JointState on "
        "ros2.joint_states; the base reads geometry_msgs/msg/Twist (TwistStamped with "
        "ros2.twist_stamped) on ros2.cmd_vel and publishes nav_msgs/msg/Odometry on "
        "ros2.odom. It integrates its plant in real time at 1/sim.dt from the scenario's "
        "start (override it with --set arm.q0=[...] or --set base.start=[...]) within the "
        "scenario's [safety] limits. SIGINT or SIGTERM stops it.",
    )
    r.add_argument("role", choices=("arm", "base"), help="which robot")
    r.add_argument(
        "--plant",
        choices=("kinematic", "mujoco"),
        default="kinematic",
        help="kinematic: the thesis's integration (default); mujoco: the physics plant",
    )
    r.add_argument(
        "--namespace", metavar="NS", help="the node's namespace (default ros2.namespace)"
    )
    r.add_argument(
        "--command-timeout",
        type=float,
        default=0.5,
        metavar="S",
        help="stop when no command came for S seconds (default 0.5, diff_drive_controller's "
        "cmd_vel_timeout; 0: hold the last command, as a JointGroupVelocityController does)",
    )
    r.add_argument("--for", dest="seconds", type=float, metavar="SECONDS",
                   help="stop after this many seconds (default: until SIGINT/SIGTERM)")  # fmt: skip
    add_scenario_args(r, "thesis-online")
    r.set_defaults(func=run_robot)

    from coordinator.cli.view import add_watch_args

    b = verbs.add_parser(
        "bridge",
        help="publish a pair's run live on ROS 2, joining its network read-only",
        description="Hear a pair's robots as the read-only viewer (as 'rendezvous view' does: "
        "with --keys, the folder's viewer identity, which the hub lets only subscribe) and "
        "publish each tick on ROS 2 under --namespace: JointState, robot_description "
        "(transient local), Odometry, the commands, the meeting point (PointStamped and "
        "Marker) and /tf where tf2_msgs is installed — what 'run --ros2' publishes "
        "(docs/ros2.md). Ctrl-C stops.",
    )
    add_watch_args(b)
    b.add_argument(
        "--namespace",
        default="rendezvous",
        metavar="NS",
        help="the topics' namespace (default rendezvous)",
    )
    b.set_defaults(func=run_bridge)


def run_robot(args) -> int:
    from common.config.cliargs import scenario_from_args
    from common.ros2 import require_rclpy
    from common.ros2.robots import SimulatedRobot

    if not args.command_timeout >= 0:
        raise ConfigError("--command-timeout must be >= 0")
    if args.seconds is not None and not args.seconds > 0:
        raise ConfigError("--for must be > 0")
    if args.namespace:
        from common.ros2.settings import check_name

        check_name("--namespace", args.namespace)
    require_rclpy()
    args.overrides = [*args.overrides, f'sim.plant="{args.plant}"']
    sc = scenario_from_args(args)
    arm = limits = None
    if args.role == "arm":
        from common.assembly.factory import arm_from_scenario, joint_bounds

        arm = arm_from_scenario(sc)
        limits = joint_bounds(sc, arm)
    robot = SimulatedRobot(args.role, sc, args.namespace, args.command_timeout, arm=arm,
                           limits=limits)  # fmt: skip
    stop = threading.Event()

    def handler(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    cmd, state = robot.topics
    print(f"[{args.role} robot] {args.plant} plant at {1 / sc.sim.dt:g} Hz: commands on {cmd}, "
          f"state on {state}", file=sys.stderr, flush=True)  # fmt: skip
    try:
        robot.run(stop, args.seconds)
    finally:
        robot.close()
    c = robot.counts
    print(f"[{args.role} robot] stopped: {c['states']} states published, {c['commands']} "
          f"commands applied, {c['dropped']} dropped, {c['timeouts']} command timeouts, "
          f"{c['late_ticks']} ticks over a period late (at most {c['late_max_s'] * 1e3:.1f} ms)",
          file=sys.stderr)  # fmt: skip
    return 0


def run_bridge(args) -> int:
    from common.ros2 import require_rclpy
    from common.ros2.bridge import Ros2Bridge
    from coordinator.cli.view import watch_pair

    require_rclpy()

    def started(bridge, check: str) -> str:
        tf = "" if bridge.has_tf else "; no /tf (tf2_msgs not installed)"
        return (f"bridging pair {args.pair} to ROS 2 under {bridge.prefix} (ROS_DOMAIN_ID "
                f"{bridge.domain}; {check}{tf})")  # fmt: skip

    return watch_pair(args, lambda sc, arm: Ros2Bridge(sc, arm, args.namespace), started)
