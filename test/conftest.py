"""Test environment: DDS on this machine only, a domain id of this run's own, logs in tmp."""
from __future__ import annotations

import os
import random
import tempfile

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(100, 199)))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="thor_roslog_"))
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from thor_dynamics.params import load_vehicle  # noqa: E402


@pytest.fixture(scope="session")
def spartan():
    return load_vehicle("spartan")


@pytest.fixture(scope="session")
def mini():
    return load_vehicle("mini")


@pytest.fixture()
def ctx():
    """An rclpy context of its own for in-process node tests, shut down after the test."""
    import thor_msgs_py.env  # noqa: F401  (before rclpy)
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


@pytest.fixture(scope="session", autouse=True)
def _fast_dds_files_of_this_run():
    """At the end of the run, remove the Fast DDS shared-memory and port files this run's
    processes left behind (no process maps them any more); files that were there before
    the run, or that a live process still maps, are left alone."""
    from graph_helpers import cleanup_shm, shm_files

    before = shm_files()
    yield
    cleanup_shm(before)
