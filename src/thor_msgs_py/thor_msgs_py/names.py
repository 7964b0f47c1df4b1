"""Names that cross a package boundary: topics, frames, actuator names, conventions.

This is the single place where topic strings are typed (../shared/INTERFACES.md).

Quaternion convention, used everywhere in the project: ``(w, x, y, z)``, rotating
body-frame vectors into the world frame (``v_world = q ⊗ v_body ⊗ q*``).
World frame: ENU, z up, ground at z = 0. Body frame ``thor/base_link``: origin at the
centre of mass, x toward the starboard wing tip along the quarter-chord line, z along the
hover spin axis (up in hover), y = z × x.
"""
from __future__ import annotations

from typing import Final

WORLD_FRAME: Final = "world"
BODY_FRAME: Final = "thor/base_link"

TOPIC_IMU: Final = "/thor/imu"
TOPIC_MAG: Final = "/thor/mag"
TOPIC_MOCAP_POSE: Final = "/thor/mocap/pose"
TOPIC_ACTUATORS: Final = "/thor/actuators"
TOPIC_BATTERY: Final = "/thor/battery"
TOPIC_MODE: Final = "/thor/mode"
TOPIC_GROUND_TRUTH: Final = "/thor/ground_truth/odom"
TOPIC_CLOCK: Final = "/clock"

# Actuator order of /thor/actuators and of every command vector in the cores.
ACTUATOR_NAMES: Final = (
    "motor_port",
    "motor_starboard",
    "flap_port",
    "flap_starboard",
    "wing_port",
    "wing_starboard",
)

# Message types of the topics every recording has (ROS 2 names).
TOPIC_TYPES: Final = {
    TOPIC_IMU: "sensor_msgs/msg/Imu",
    TOPIC_MAG: "sensor_msgs/msg/MagneticField",
    TOPIC_MOCAP_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_ACTUATORS: "sensor_msgs/msg/JointState",
    TOPIC_MODE: "std_msgs/msg/String",
    TOPIC_GROUND_TRUTH: "nav_msgs/msg/Odometry",
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
}

# Topics a recording must have to be analysed (ground truth is never among them).
REQUIRED_TOPICS: Final = (TOPIC_IMU, TOPIC_MAG, TOPIC_MOCAP_POSE, TOPIC_ACTUATORS)

# BT_FLARE, BT_SPIN: the planned back transition cruise -> hover (thor_transition.sequencer),
# appended so that the indices of the others (PhaseSetpoint's wire form) stay.
FLIGHT_MODES: Final = ("HOVER", "FT_A", "FT_B", "CRUISE", "ABORT", "BT_FLARE", "BT_SPIN")

# Topics an imported recording may have beyond TOPIC_TYPES (docs/import.md):
# a position-only motion capture (no attitude), and the battery.
TOPIC_MOCAP_POSITION: Final = "/thor/mocap/position"
IMPORT_TOPIC_TYPES: Final = {
    TOPIC_MOCAP_POSITION: "geometry_msgs/msg/PointStamped",
    TOPIC_BATTERY: "sensor_msgs/msg/BatteryState",
}
