"""DDS environment for every process of the project that uses rclpy.

Import this module (or call :func:`apply_ros_env`) before ``import rclpy``. Discovery is
kept on this machine: without ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` Fast DDS
multicasts out of the machine, which this project never does unless asked
(:data:`NETWORK_ENV`). The project's Fast DDS profile (:data:`FASTDDS_PROFILES`) also binds
every receiving UDP socket to 127.0.0.1 (shared memory stays the data path), so nothing
from outside the machine reaches a node.

:func:`die_with_parent` (Linux): a node started by the launcher ends when the launcher does,
even when it is SIGKILLed (:data:`PARENT_ENV`).
"""
from __future__ import annotations

import os
import time
from collections.abc import MutableMapping
from pathlib import Path

#: Environment variable naming the scheduling policy of a node's process (:func:`apply_scheduling`).
SCHED_ENV = "THOR_SCHED_POLICY"
#: Its values: Linux ``SCHED_BATCH`` (a thread that wakes up does not preempt the one
#: running) or ``SCHED_OTHER`` (the default policy).
SCHED_POLICIES = ("batch", "other")

#: The project's Fast DDS profile (scheduling of Fast DDS's own threads, transports on the
#: loopback interface and shared memory; no QoS): see the file.
FASTDDS_PROFILES = Path(__file__).resolve().parent / "config" / "fastdds_profiles.xml"
#: The same without the loopback binding, for :data:`NETWORK_ENV`.
FASTDDS_PROFILES_NETWORK = Path(__file__).resolve().parent / "config" / "fastdds_profiles_network.xml"
#: ``THOR_DDS_NETWORK=1``: a real multi-machine setup (``thor-launch --network``): discovery
#: on the subnet and UDP on every interface. Never set by the project itself.
NETWORK_ENV = "THOR_DDS_NETWORK"
#: Set by the launcher for its children: the launcher's PID (:func:`die_with_parent`).
PARENT_ENV = "THOR_PARENT_PID"


def apply_ros_env(environ: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Force localhost-only DDS discovery in ``environ`` (default: this process), unless
    :data:`NETWORK_ENV` is ``1``.

    Also points Fast DDS at the project's profile (:data:`FASTDDS_PROFILES`) unless
    ``FASTRTPS_DEFAULT_PROFILES_FILE`` is already set (a user's own profile wins) or
    ``THOR_FASTDDS_PROFILE=0``. With ``THOR_DDS_NETWORK=1`` (:data:`NETWORK_ENV`, a
    multi-machine setup) discovery is ``SUBNET`` and the profile
    :data:`FASTDDS_PROFILES_NETWORK` (no loopback binding).
    """
    env = os.environ if environ is None else environ
    network = env.get(NETWORK_ENV, "") == "1"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if network else "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    profile = FASTDDS_PROFILES_NETWORK if network else FASTDDS_PROFILES
    if env.get("THOR_FASTDDS_PROFILE", "1") != "0" and profile.is_file():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(profile))
    return env


def sched_policy_name() -> str:
    """The scheduling policy of the calling thread: ``batch``, ``other``, another name, or
    ``unknown`` where the platform does not say."""
    getter = getattr(os, "sched_getscheduler", None)
    if getter is None:
        return "unknown"
    policy = getter(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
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


#: SCHED_FIFO priority the realtime simulator's stepping thread asks for
#: (:func:`request_realtime_priority`): low among real-time threads (the kernel's own
#: interrupt threads run at 50), above every fair-scheduled thread.
REALTIME_PRIORITY = 10


def request_realtime_priority(priority: int) -> int | None:
    """Put the calling thread in ``SCHED_FIFO`` at ``priority`` (1-99) where this process may
    (root with CAP_SYS_NICE, or an ``RLIMIT_RTPRIO`` of at least ``priority``: ``ulimit -r``);
    return the priority in force, or None where it may not (the thread stays as it was).

    A real-time thread that wakes runs at once on a core whose current thread is
    fair-scheduled, whatever the other work on the machine; no nice or slice setting gives
    that, and a fair-scheduled thread waits its turn behind other jobs. The flag
    ``SCHED_RESET_ON_FORK`` is set too, so that threads and processes it starts later run in
    the ordinary policy again. The kernel's real-time throttling (95 % of each second by
    default) bounds what a runaway real-time thread can take; :func:`leave_realtime_priority`
    returns it to the ordinary policy.
    """
    if priority <= 0 or not hasattr(os, "SCHED_FIFO") or not hasattr(os, "sched_setscheduler"):
        return None
    policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except (PermissionError, OSError, ValueError):
        return None
    return os.sched_getparam(0).sched_priority


def leave_realtime_priority() -> None:
    """Put the calling thread back in the ordinary fair policy (``SCHED_OTHER``)."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


#: The time slice the realtime simulator's thread asks for (:func:`request_wakeup_slice`), s:
#: about one physics step's CPU (~0.3 ms of each 1 ms).
REALTIME_SLICE_S = 0.0003


def request_wakeup_slice(slice_s: float) -> float | None:
    """Ask Linux's fair scheduler (EEVDF, kernel 6.12 on) for a short time slice for the
    calling thread, so that it preempts the thread running when it wakes; return the slice
    in force, s, or None where the platform has no ``sched_setattr`` slice.

    A thread that sleeps to a deadline every millisecond and wakes to find both cores busy
    otherwise waits for the running thread's slice to end, in practice the next scheduler
    tick (4 ms at HZ=250: one control tick, a late step). A short slice gives the woken
    thread the earlier virtual deadline, so the kernel switches to it at once; its share of
    the CPU does not change (that is its weight, i.e. nice), and no privilege is needed (no
    CAP_SYS_NICE, unlike a real-time policy or a lower nice). The thread's policy and nice
    stay as they are. The kernel clamps the slice to 0.1-100 ms.
    """
    import ctypes
    import struct
    import sys

    if not sys.platform.startswith("linux") or os.uname().machine not in ("x86_64", "aarch64"):
        return None
    nr_setattr, nr_getattr = (314, 315) if os.uname().machine == "x86_64" else (274, 275)
    fmt = "IIQiIQQQII"  # struct sched_attr (VER1, 56 bytes)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        policy = os.sched_getscheduler(0)
        nice = os.getpriority(os.PRIO_PROCESS, 0)  # tid 0: this thread on Linux
        if policy not in (os.SCHED_OTHER, os.SCHED_BATCH):
            return None
        attr = ctypes.create_string_buffer(struct.pack(fmt, 56, policy, 0, nice, 0, round(slice_s * 1e9),
                                                       0, 0, 0, 0), 56)
        if libc.syscall(nr_setattr, 0, attr, 0) != 0:
            return None
        out = ctypes.create_string_buffer(56)
        if libc.syscall(nr_getattr, 0, out, 56, 0) != 0:
            return None
    except (OSError, AttributeError):
        return None
    runtime_ns = struct.unpack(fmt, out.raw)[5]
    return runtime_ns * 1e-9 if runtime_ns else None


def die_with_parent(environ: MutableMapping[str, str] | None = None, grace_s: float = 10.0) -> bool:
    """End this process with the launcher that started it (Linux), if :data:`PARENT_ENV` names it.

    The kernel sends SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG)``), which a
    node takes as its ordinary stop (the recorder closes its recording). A daemon thread
    also watches the parent; ``grace_s`` after it is gone a process still running (its stop
    hung) ends with ``os._exit(70)``. A launcher already gone when this runs: SIGTERM at once.
    Returns whether the watch is armed.
    """
    import signal
    import threading

    env = os.environ if environ is None else environ
    text = env.get(PARENT_ENV, "")
    if not text:
        return False
    try:
        parent = int(text)
    except ValueError:
        raise ValueError(f"{PARENT_ENV}={text!r}: must be a process id") from None
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # not Linux: the watch thread alone

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGTERM)  # also where the parent-death signal did not come
        time.sleep(grace_s)
        os._exit(70)

    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGTERM)
    threading.Thread(target=watch, name="thor-parent-watch", daemon=True).start()
    return True


apply_ros_env()
