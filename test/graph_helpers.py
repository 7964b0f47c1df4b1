"""Helpers of the node and graph tests: processes, DDS shared-memory clean-up."""
from __future__ import annotations

import glob
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

TEST_DIR = Path(__file__).resolve().parent


def env():
    """Environment of a child process: this run's domain and log dir, test/ importable."""
    e = dict(os.environ)
    e["PYTHONPATH"] = str(TEST_DIR) + (os.pathsep + e["PYTHONPATH"] if e.get("PYTHONPATH") else "")
    e["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return e


def launch(out, *args, **popen):
    """Start ``thor-launch flight`` (as a module of this interpreter)."""
    cmd = [sys.executable, "-m", "thor_msgs_py.launch", "flight", "--out", str(out), *map(str, args)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(), **popen)


@contextmanager
def launched(out, *args):
    """``launch(out, *args)`` for a ``with`` block: on leaving it the launcher is killed if it
    still runs and the DDS shared-memory files it left are removed."""
    before = shm_files()
    proc = launch(out, *args)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        cleanup_shm(before)


def summary_line(stdout, prefix):
    for line in stdout.splitlines():
        if line.startswith(prefix + " summary "):
            return json.loads(line[len(prefix) + len(" summary "):])
    raise AssertionError(f"no '{prefix} summary' line in:\n{stdout}")


def wait_for_text(path, text, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if text in Path(path).read_text(errors="replace"):
                return
        except OSError:
            pass
        time.sleep(0.05)
    raise AssertionError(f"{text!r} did not appear in {path} within {timeout_s} s")


def shm_files():
    """Fast DDS shared-memory segments, their locks and port semaphores."""
    return set(glob.glob("/dev/shm/fastrtps_*")) | set(glob.glob("/dev/shm/sem.fastrtps_*"))


def _mapped_shm():
    used = set()
    for maps in glob.glob("/proc/[0-9]*/maps"):
        try:
            with open(maps, errors="replace") as f:
                for line in f:
                    if "fastrtps_" in line and "/dev/shm/" in line:
                        used.add(line.split()[-1])
        except OSError:
            continue
    return used


def cleanup_shm(before):
    """Remove Fast DDS shared-memory files that appeared since ``before`` and that no
    process maps any more (left by a process a test killed)."""
    new = shm_files() - set(before)
    if not new:
        return []
    used = _mapped_shm()
    removed = []
    for f in sorted(new):
        base = f[:-3] if f.endswith("_el") else f
        if f in used or base in used:
            continue
        try:
            os.unlink(f)
            removed.append(f)
        except OSError:
            pass
    return removed


def kill(pid, sig=signal.SIGKILL):
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def spin(executor, seconds, until=None, each=None):
    """Spin ``executor`` for ``seconds`` of wall time, or until ``until()`` holds (True then);
    ``each()`` after every spin (e.g. a recorder's discovery)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if until is not None and until():
            return True
        executor.spin_once(timeout_sec=0.05)
        if each is not None:
            each()
    return until is not None and until()
