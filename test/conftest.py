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
