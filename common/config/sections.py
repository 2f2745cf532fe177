"""The schema's sections for the base's cameras (``[camera]``) and the ROS 2 interfaces
(``[ros2]``), kept apart from :mod:`common.config.schema` for their length."""

from __future__ import annotations

from common.config.fields import NONNEG, POS, RELIABILITY, F

__all__ = ["CAMERA", "ROS2"]

CAMERA: dict = {
    "width": F("int", 640, "image width (px)", minimum=16, maximum=4096),
    "height": F("int", 480, "image height (px)", minimum=16, maximum=4096),
    "fovy": F("float", 70.0, "vertical field of view (degrees)", **POS, maximum=179.0),
    "fps": F("float", 30.0, "frames per second of each camera", **POS, maximum=1000.0),
    "record_fps": F(
        "float",
        5.0,
        "camera frames kept in run.mcap per second, the cameras together (JPEG, with the "
        "calibration and the markers found); 0: none",
        **NONNEG,
        maximum=1000.0,
    ),
    "ideal": F(
        "bool",
        False,
        "true: the rendered pinhole image as it is; false: a real camera's flaws "
        "(distortion, motion blur, noise: common.perception.camera_model)",
    ),
    "noise": F("float", 2.0, "pixel read noise, σ in grey levels of 255", **NONNEG, maximum=255.0),
    "distortion": F(
        "floats",
        [-0.1, 0.02, 5e-4, -5e-4, 0.0],
        "lens distortion [k1, k2, p1, p2, k3] (OpenCV's radial–tangential model); the "
        "detector undistorts with these (its calibration)",
        maximum=10.0,
    ),
    "exposure": F(
        "float",
        0.008,
        "exposure time (s): motion blur from the camera's turn",
        **NONNEG,
        maximum=1.0,
    ),
    "latency": F("float", 0.05, "capture to estimate: render, detect, hand over (s)", **NONNEG),
    "marker_size": F("float", 0.12, "side of each ArUco marker's black square (m)", **POS),
    "face_size": F("float", 0.14, "side of the marker cube's faces (m)", **POS),
    "switch_speed": F(
        "float",
        0.003,
        "phase switch when the seen end effector's estimated speed is below (m/s)",
        **POS,
    ),
    "switch_distance": F(
        "float",
        0.003,
        "and the tracked point within this of the seen "
        "end effector (m; online.switch_distance with the network)",
        **POS,
    ),
    "predict_for": F("float", 1.0, "marker lost: predict for this long, then hold (s)", **NONNEG),
    "search": F(
        "str",
        "mount",
        "never seen yet: mount (face where the arm is bolted down — the base knows it, as it "
        "knows the floor — scanning ±search_sweep about it while closing to "
        "search_standoff) or rotate (round 1's: rotate in place at search_rate)",
        choices=("mount", "rotate"),
    ),
    "search_rate": F(
        "float", 0.4, "the search's turn rate (rad/s; rotate: in place at it)", **NONNEG
    ),
    "search_sweep": F(
        "float", 0.35, "mount search: the scan's half-width about the mount (rad)", **NONNEG
    ),
    "search_standoff": F(
        "float", 1.6, "mount search: close to this distance from the mount (m)", **POS
    ),
    "search_speed": F("float", 0.15, "mount search: at most this fast (m/s)", **NONNEG),
    "kf_r": F("float", 1e-6, "measurement variance of a near camera fix (m², rad²)", **POS),
    "gate": F(
        "float",
        16.27,
        "outlier gate: a fix whose squared Mahalanobis distance to the prediction is above "
        "this is rejected (16.27: χ² with 3 degrees of freedom, p = 0.999; 0: no gate)",
        **NONNEG,
    ),
    "gate_floor": F(
        "floats",
        [0.02, 0.1],
        "the gate's floor under the prediction's spread, [m, rad]: what the constant-"
        "velocity model misses of an accelerating end effector between frames (an IPPE "
        "flip, ≈ 0.8 rad, stays far outside)",
        maximum=10.0,
    ),
    "gate_reinit": F(
        "int",
        5,
        "this many fixes rejected in a row re-initialise the filter on the newest (the "
        "gate cannot lock onto a wrong track)",
        minimum=1,
        maximum=1000,
    ),
    "near": F(
        "float",
        1.2,
        "fixes from within this range give the end effector's pose; "
        "from farther only its position, from the faces' centres (m)",
        **POS,
    ),
}

ROS2: dict = {
    # sim.plant = ros2: the agents drive ROS 2 robots (common.ros2); topic names
    # without a leading '/' resolve in the namespace
    "namespace": F("str", "", "namespace of the agents' ROS 2 nodes (empty: the root)"),
    "joints": F(
        "strs",
        [],
        "the arm's joint names as the robot reports them, one per URDF joint in the "
        "URDF's order (empty: the URDF's names); commands hold one velocity per entry",
    ),
    "arm_command": F(
        "str",
        "forward_velocity_controller/commands",
        "the arm's joint velocity commands (std_msgs/msg/Float64MultiArray; ros2_control's "
        "JointGroupVelocityController)",
    ),
    "arm_command_mode": F(
        "str",
        "velocity",
        "what the arm's commands hold: velocity (a JointGroupVelocityController) or "
        "position (a JointGroupPositionController, e.g. lbr_fri_ros2_stack's "
        "forward_position_controller: the agent integrates its velocity from the measured "
        "start, within the URDF's joint limits)",
        choices=("velocity", "position"),
    ),
    "joint_states": F("str", "joint_states", "the arm's state (sensor_msgs/msg/JointState)"),
    "cmd_vel": F("str", "cmd_vel", "the base's velocity commands (geometry_msgs Twist)"),
    "twist_stamped": F(
        "bool",
        False,
        "publish geometry_msgs/msg/TwistStamped on cmd_vel (Jazzy's diff_drive_controller) "
        "instead of Twist",
    ),
    "odom": F("str", "odom", "the base's state (nav_msgs/msg/Odometry)"),
    "odom_origin": F(
        "floats",
        [0.0, 0.0, 0.0],
        "the odometry frame's pose [x, y, θ] in the world of the arm's mount (m, m, rad): "
        "a diff_drive_controller's odometry starts at zero where the base was switched on",
        length=3,
    ),
    "world_frame": F("str", "world", "the frame of the arm's mount and of the odometry"),
    "odom_frame": F("str", "odom", "frame_id of the base's odometry and commands"),
    "base_frame": F("str", "base_link", "child_frame_id of the base's odometry"),
    "command_reliability": F(
        "str", "reliable", "QoS reliability of the commands", choices=RELIABILITY
    ),
    "state_reliability": F(
        "str",
        "reliable",
        "QoS reliability the states are read with (best_effort also hears a sensor-data publisher)",
        choices=RELIABILITY,
    ),
    "depth": F("int", 10, "QoS history depth of every topic", minimum=1, maximum=1000),
    "stale_periods": F(
        "float",
        10.0,
        "the robot's state is stale when none came for this many ticks (sim.dt) while the "
        "agent drives it: zero velocity, and the agent stops (10 ticks of 10 ms: above what a "
        "busy 2-core host holds a process back, below diff_drive_controller's 0.5 s)",
        minimum=1.0,
        maximum=1000.0,
    ),
    "wait": F("float", 10.0, "seconds an agent waits for its robot's first state", **POS),
    "allow_publishers": F(
        "strs",
        [],
        "full node names (/ns/node) also allowed to publish on the command and state topics; "
        "any other node there but the agent's own and the robot's (its state's publisher when "
        "the first state came) stops the robots (by name, which a rogue could borrow: a "
        "domain of its own is the real boundary, docs/ros2.md)",
    ),
}
