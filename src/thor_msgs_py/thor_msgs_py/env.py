"""DDS environment for every process of the project that uses rclpy.

Import this module (or call :func:`apply_ros_env`) before ``import rclpy``. Discovery is
kept on this machine: without ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` Fast DDS
multicasts out of the machine, which this project never does.
"""
from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

#: Environment variable naming the scheduling policy of a node's process (:func:`apply_scheduling`).
SCHED_ENV = "THOR_SCHED_POLICY"
#: Its values: Linux ``SCHED_BATCH`` (a thread that wakes up does not preempt the one
#: running) or ``SCHED_OTHER`` (the default policy).
SCHED_POLICIES = ("batch", "other")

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


def sched_policy_name() -> str:
    """The scheduling policy of the calling thread: ``batch``, ``other``, another name, or
    ``unknown`` where the platform does not say."""
    getter = getattr(os, "sched_getscheduler", None)
    if getter is None:
        return "unknown"
    policy = getter(0)
    names = {getattr(os, f"SCHED_{n.upper()}", None): n for n in ("batch", "other", "idle", "fifo", "rr")}
    return names.get(policy, str(policy))


def apply_scheduling(environ: MutableMapping[str, str] | None = None) -> str:
    """Put the calling thread in the policy :data:`SCHED_ENV` names; return the one in force.

    Call it first thing in a node's ``main()``, before ``rclpy.init``: the threads Fast DDS
    and rclpy start later inherit it. Unset or empty: nothing changes. Why ``batch`` in
    lockstep (the launcher's default there): docs/nodes.md, "Scheduling". Both policies are
    open to unprivileged processes. Where the platform has no ``SCHED_BATCH`` the thread
    stays as it is.

    Raises
    ------
    ValueError
        If the variable holds anything but one of :data:`SCHED_POLICIES`.
    """
    env = os.environ if environ is None else environ
    want = env.get(SCHED_ENV, "").strip().lower()
    if not want:
        return sched_policy_name()
    if want not in SCHED_POLICIES:
        raise ValueError(f"{SCHED_ENV}={env[SCHED_ENV]!r}: must be one of {', '.join(SCHED_POLICIES)} (or unset)")
    setter = getattr(os, "sched_setscheduler", None)
    policy = getattr(os, f"SCHED_{want.upper()}", None)
    if setter is not None and policy is not None:
        setter(0, policy, os.sched_param(0))
    return sched_policy_name()


apply_ros_env()
