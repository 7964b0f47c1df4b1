"""The DDS environment the project sets for its processes: localhost discovery, the Fast
DDS profile (the event thread in SCHED_BATCH) and the nodes' scheduling policy
(``THOR_SCHED_POLICY``, batch in lockstep flights)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from thor_msgs_py.env import (
    FASTDDS_PROFILES, FASTDDS_PROFILES_NETWORK, NETWORK_ENV, PARENT_ENV, SCHED_ENV, apply_ros_env, apply_scheduling,
)

NS = {"d": "http://www.eprosima.com"}


def test_apply_ros_env_points_fast_dds_at_the_project_profile():
    env = apply_ros_env({})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILES)
    assert FASTDDS_PROFILES.is_file()


def test_a_users_own_profile_wins_and_the_profile_can_be_switched_off():
    assert apply_ros_env({"FASTRTPS_DEFAULT_PROFILES_FILE": "/x/mine.xml"})["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/x/mine.xml"
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in apply_ros_env({"THOR_FASTDDS_PROFILE": "0"})
    # discovery stays local whatever else is set
    assert apply_ros_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_the_profile_sets_scheduling_and_heartbeats_and_no_ros_qos():
    root = ET.parse(FASTDDS_PROFILES).getroot()
    participants = root.findall("d:profiles/d:participant", NS)
    assert len(participants) == 1 and participants[0].get("is_default_profile") == "true"
    policy = participants[0].find("d:rtps/d:timed_events_thread/d:scheduling_policy", NS)
    assert policy is not None and policy.text == "3"  # SCHED_BATCH on Linux
    writers = root.findall("d:profiles/d:data_writer", NS)
    assert len(writers) == 1 and writers[0].get("is_default_profile") == "true"
    assert [c.tag.split("}")[1] for c in writers[0]] == ["times"]  # no <qos>: the ROS QoS stay thor_msgs_py.qos's
    hb = writers[0].find("d:times/d:heartbeatPeriod", NS)
    assert hb is not None and int(hb.findtext("d:sec", namespaces=NS)) == 0
    assert 1e-3 <= int(hb.findtext("d:nanosec", namespaces=NS)) * 1e-9 <= 0.2
    assert not root.findall("d:profiles/d:data_reader", NS)


def test_the_profile_binds_udp_to_the_loopback_interface_and_leaves_shared_memory_to_rmw():
    """One UDPv4 transport whitelisted to 127.0.0.1; no shared-memory transport of its own:
    rmw_fastrtps adds one under LOCALHOST, and a second one doubles every sample (the node
    test checks a process maps one segment)."""
    root = ET.parse(FASTDDS_PROFILES).getroot()
    descriptors = {d.findtext("d:transport_id", namespaces=NS): d
                   for d in root.findall("d:profiles/d:transport_descriptors/d:transport_descriptor", NS)}
    rtps = root.find("d:profiles/d:participant/d:rtps", NS)
    used = [t.text for t in rtps.findall("d:userTransports/d:transport_id", NS)]
    assert rtps.findtext("d:useBuiltinTransports", namespaces=NS) == "false"
    assert [descriptors[t].findtext("d:type", namespaces=NS) for t in used] == ["UDPv4"]
    udp = descriptors[used[0]]
    assert [a.text for a in udp.findall("d:interfaceWhiteList/d:address", NS)] == ["127.0.0.1"]


def test_the_network_option_drops_only_the_loopback_binding():
    env = apply_ros_env({NETWORK_ENV: "1"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILES_NETWORK)
    assert apply_ros_env({NETWORK_ENV: "0"})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    net = ET.parse(FASTDDS_PROFILES_NETWORK).getroot()
    assert not net.findall("d:profiles/d:transport_descriptors", NS)
    assert net.find("d:profiles/d:participant/d:rtps/d:userTransports", NS) is None

    def rest(root):  # everything but the transports, as text
        for parent in root.iter():
            for child in list(parent):
                tag = child.tag.split("}")[1]
                if tag in ("transport_descriptors", "useBuiltinTransports", "userTransports"):
                    parent.remove(child)
        return ET.tostring(root)
    assert rest(net) == rest(ET.parse(FASTDDS_PROFILES).getroot())


def test_a_process_started_with_the_parent_pid_dies_with_its_parent():
    """die_with_parent: the child of a SIGKILLed parent gets SIGTERM from the kernel."""
    import signal
    import time

    child = ("import signal, sys, time\n"
             "from thor_msgs_py.env import die_with_parent\n"
             "signal.signal(signal.SIGTERM, lambda *a: sys.exit(15))\n"
             "die_with_parent()\n"
             "print('armed', flush=True)\n"
             "time.sleep(60)\n")
    parent = ("import os, subprocess, sys\n"
              "p = subprocess.Popen([sys.executable, '-c', sys.argv[1]], "
              f"env={{**os.environ, '{PARENT_ENV}': str(os.getpid())}}, stdout=subprocess.PIPE, text=True)\n"
              "assert p.stdout.readline().strip() == 'armed'\n"
              "print(p.pid, flush=True)\n"
              "p.wait()\n")
    proc = subprocess.Popen([sys.executable, "-c", parent, child], stdout=subprocess.PIPE, text=True,
                            env={k: v for k, v in os.environ.items() if k != PARENT_ENV})
    pid = int(proc.stdout.readline())
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    break  # dead, not yet reaped by its new parent
        except OSError:
            break
        time.sleep(0.05)
    else:
        os.kill(pid, signal.SIGKILL)
        raise AssertionError("the child outlived its SIGKILLed parent by 5 s")
    with pytest.raises(ValueError, match=PARENT_ENV):
        from thor_msgs_py.env import die_with_parent

        die_with_parent({PARENT_ENV: "not-a-pid"})


_THREADS = r"""
import json, os, sys
import thor_msgs_py.env  # what every THOR process does before rclpy
if sys.argv[1] == "node-main":  # what a node's main() does first
    thor_msgs_py.env.apply_scheduling()
import rclpy
rclpy.init()
node = rclpy.create_node("thor_env_probe")
out = {}
for tid in os.listdir("/proc/self/task"):
    with open(f"/proc/self/task/{tid}/comm") as f:
        name = "main" if int(tid) == os.getpid() else f.read().strip()
    out.setdefault(name, []).append(os.sched_getscheduler(int(tid)))
node.destroy_node()
rclpy.shutdown()
print(json.dumps(out))
"""


def _thread_policies(mode: str, **env: str) -> dict[str, list[int]]:
    full = {**os.environ, **env}
    full.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    if SCHED_ENV not in env:
        full.pop(SCHED_ENV, None)
    proc = subprocess.run([sys.executable, "-c", _THREADS, mode], capture_output=True, text=True, env=full,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "XMLPARSER" not in proc.stderr, proc.stderr[-2000:]  # Fast DDS rejected the profile
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


@pytest.mark.skipif(not hasattr(os, "SCHED_BATCH"), reason="Linux scheduling policies")
def test_fast_dds_applies_the_profile_to_its_event_thread():
    threads = _thread_policies("plain")
    events = [p for name, ps in threads.items() if name.startswith("dds.ev") for p in ps]
    assert events and all(p == os.SCHED_BATCH for p in events), threads
    assert threads["main"] == [os.SCHED_OTHER], threads  # the node's own thread is untouched
    off = _thread_policies("plain", THOR_FASTDDS_PROFILE="0")
    assert all(p == os.SCHED_OTHER for name, ps in off.items() if name.startswith("dds.ev") for p in ps), off



def test_writers_matched_needs_every_listed_writer_matched_enough():
    from thor_msgs_py.qos import writers_matched

    class Pub:
        def __init__(self, n: int) -> None:
            self.n = n

        def get_subscription_count(self) -> int:
            return self.n

    pubs = {"/a": Pub(2), "/b": Pub(1), "/mode": Pub(0)}
    assert writers_matched(pubs, {"/a": 2, "/b": 1})  # /mode not asked for
    assert not writers_matched(pubs, {"/a": 3, "/b": 1})
    assert not writers_matched(pubs, {"/a": 2, "/mode": 1})


@pytest.mark.skipif(not hasattr(os, "SCHED_BATCH"), reason="Linux scheduling policies")
def test_a_node_in_batch_has_every_thread_in_batch_and_other_leaves_the_profile_alone():
    batch = _thread_policies("node-main", **{SCHED_ENV: "batch"})
    assert len(batch) > 2 and all(p == os.SCHED_BATCH for ps in batch.values() for p in ps), batch
    other = _thread_policies("node-main", **{SCHED_ENV: "other"})
    assert other["main"] == [os.SCHED_OTHER]
    assert any(p == os.SCHED_OTHER for name, ps in other.items() if name.startswith("dds.shm") for p in ps), other
    assert all(p == os.SCHED_BATCH for name, ps in other.items() if name.startswith("dds.ev") for p in ps), other


def test_a_bad_sched_policy_is_refused_naming_the_variable_and_a_node_exits_2():
    with pytest.raises(ValueError, match=f"{SCHED_ENV}='fifo': must be one of batch, other"):
        apply_scheduling({SCHED_ENV: "fifo"})
    if hasattr(os, "sched_getscheduler"):
        before = os.sched_getscheduler(0)
        apply_scheduling({SCHED_ENV: ""})
        assert os.sched_getscheduler(0) == before  # unset or empty: nothing changes
    proc = subprocess.run([sys.executable, "-m", "thor_dynamics.sim_node"], capture_output=True, text=True,
                          env={**os.environ, SCHED_ENV: "realtime"}, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"thor-sim-node: {SCHED_ENV}='realtime': must be one of batch, other (or unset)"], proc.stderr


def test_the_launcher_schedules_lockstep_in_batch_unless_others_hold_the_cores(tmp_path):
    from thor_msgs_py.launch import busy_cores, sched_policy_for

    assert sched_policy_for("auto", "lockstep", 0.0)[0] == "batch"
    assert sched_policy_for("auto", "lockstep", None)[0] == "batch"  # no /proc/stat
    policy, why = sched_policy_for("auto", "lockstep", 1.2)
    assert policy == "other" and "1.2 cores busy" in why
    assert sched_policy_for("auto", "realtime", 0.0)[0] == "other"
    assert sched_policy_for("other", "lockstep", 0.0) == ("other", "--sched other")
    assert sched_policy_for("batch", "realtime", 2.0)[0] == "batch"
    # busy_cores from a /proc/stat that advances: user + nice 300 of 400 jiffies, iowait idle
    stat = tmp_path / "stat"
    samples = iter(["cpu  100 500 0 1000 0 0 0 0 0 0\n", "cpu  200 700 0 1050 50 0 0 0 0 0\n"])

    class Advancing:
        def __fspath__(self) -> str:
            stat.write_text(next(samples))
            return str(stat)

    busy = busy_cores(0.0, stat=Advancing())
    assert busy == pytest.approx(300 / 400 * (os.cpu_count() or 1))
    assert busy_cores(0.0, stat=str(tmp_path / "missing")) is None


_PARAMS = r"""
import json, sys
import thor_msgs_py.env  # what every THOR process does before rclpy
import rclpy
from rclpy.node import Node
from thor_msgs_py.launch import _ros_args
values = json.loads(sys.argv[1])
rclpy.init(args=["--ros-args", *_ros_args(values)])
node = Node("thor_param_probe", automatically_declare_parameters_from_overrides=True)
out = {k: [node.get_parameter(k).type_.name, node.get_parameter(k).value] for k in values}
node.destroy_node()
rclpy.shutdown()
print(json.dumps(out))
"""


def test_the_launcher_passes_string_parameters_as_strings_to_rcl():
    """rcl reads '1e5' as a DOUBLE where PyYAML reads a string: a random hex flight id of digits
    and one 'e' reached the nodes as a number once. Every string goes quoted."""
    values = {"flight_id": "4589894036e1", "a": "1e5", "b": "123456789012", "c": "true", "d": "x: y", "e": ""}
    proc = subprocess.run([sys.executable, "-c", _PARAMS, json.dumps(values)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {k: ["STRING", v] for k, v in values.items()}, got


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux scheduler")
def test_the_wakeup_slice_changes_the_slice_only_not_the_policy_nor_the_nice():
    code = ("import json, os; from thor_msgs_py.env import request_wakeup_slice; os.nice(3); "
            "os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0)); s = request_wakeup_slice(0.0005); "
            "slice_ns = [int(l.split(':')[1]) for l in open('/proc/thread-self/sched') if l.startswith('se.slice')]; "
            "print(json.dumps([s, os.sched_getscheduler(0) == os.SCHED_BATCH, os.getpriority(os.PRIO_PROCESS, 0), slice_ns]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    got, batch, nice, slice_ns = json.loads(proc.stdout.strip().splitlines()[-1])
    # policy and nice stay as they were on every kernel, whether it takes the slice or not
    assert batch and nice == 3
    if got is None:
        # a kernel without the fair-class slice (Linux < 6.12) refuses it, and says so: nothing was set
        assert 500_000 not in slice_ns, slice_ns
    else:
        assert got == pytest.approx(0.0005)
        assert slice_ns in ([], [500_000])  # /proc/<pid>/sched lists the slice where the kernel has it


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux scheduler")
def test_the_realtime_priority_is_fifo_for_the_calling_thread_only_or_refused_with_nothing_changed():
    code = ("import json, os, threading; from thor_msgs_py.env import request_realtime_priority, "
            "leave_realtime_priority, sched_policy_name; "
            "none = request_realtime_priority(0); got = request_realtime_priority(3); mine = sched_policy_name(); "
            "prio = os.sched_getparam(0).sched_priority; seen = []; "
            "t = threading.Thread(target=lambda: seen.append(sched_policy_name())); t.start(); t.join(); "
            "leave_realtime_priority(); "
            "print(json.dumps([none, got, mine, prio, seen[0], sched_policy_name()]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    none, got, mine, prio, thread, after = json.loads(proc.stdout.strip().splitlines()[-1])
    assert none is None  # priority 0: never asked
    if got is None:
        # no CAP_SYS_NICE nor RLIMIT_RTPRIO: refused, and the thread is as it was
        assert mine == "other" and prio == 0
    else:
        assert (got, mine, prio) == (3, "fifo", 3)
    # a thread started later runs fair-scheduled again (SCHED_RESET_ON_FORK); leaving restores the policy
    assert thread == "other" and after == "other"


def test_the_platform_probe_counts_its_late_steps_and_leaves_the_thread_as_it_was():
    from thor_msgs_py.env import sched_policy_name
    from thor_msgs_py.jitter import platform_stalls

    before = sched_policy_name()
    # a limit of 0: every step that starts after its deadline at all is late (nearly all of them)
    fig = platform_stalls(0.05, limit_s=0.0)
    assert fig["late_steps"] >= 25 and fig["stalls"] >= 1 and fig["max_lag_ms"] > 0.0, fig
    st = fig["first_stalls"][0]
    assert st["gap_ms"] > 0 and set(st) >= {"at_s", "max_lag_ms", "ran_ms", "waited_ms"}
    assert sched_policy_name() == before
    # a limit of a second: nothing is late
    assert platform_stalls(0.02, limit_s=1.0)["late_steps"] == 0
