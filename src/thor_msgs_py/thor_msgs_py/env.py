"""DDS environment for every process of the project that uses rclpy.

Import this module (or call :func:`apply_ros_env`) before ``import rclpy``. Discovery is
kept on this machine: without ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` Fast DDS
multicasts out of the machine, which this project never does.
"""
from __future__ import annotations

import os
from collections.abc import MutableMapping


def apply_ros_env(environ: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Force localhost-only DDS discovery in ``environ`` (default: this process)."""
    env = os.environ if environ is None else environ
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


apply_ros_env()
