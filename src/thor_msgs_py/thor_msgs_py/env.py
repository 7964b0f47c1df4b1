"""DDS environment for every process of the project that uses rclpy.

Import this module (or call :func:`apply_ros_env`) before ``import rclpy``. Discovery is
kept on this machine: without ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` Fast DDS
multicasts out of the machine, which this project never does.
"""
from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

#: The project's Fast DDS profile (scheduling of Fast DDS's own threads; no QoS): see the file.
FASTDDS_PROFILES = Path(__file__).resolve().parent / "config" / "fastdds_profiles.xml"


def apply_ros_env(environ: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Force localhost-only DDS discovery in ``environ`` (default: this process).

    Also points Fast DDS at the project's profile (:data:`FASTDDS_PROFILES`) unless
    ``FASTRTPS_DEFAULT_PROFILES_FILE`` is already set (a user's own profile wins) or
    ``THOR_FASTDDS_PROFILE=0``.
    """
    env = os.environ if environ is None else environ
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if env.get("THOR_FASTDDS_PROFILE", "1") != "0" and FASTDDS_PROFILES.is_file():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(FASTDDS_PROFILES))
    return env


apply_ros_env()
