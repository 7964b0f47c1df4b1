"""Benchmark of the node graph: ``python -m thor_msgs_py.graph_bench``.

Prints, one figure a line:

* the lockstep sim-time factor of the whole graph (sim s per wall s, launcher flight of
  ``--lockstep-s`` of sim time, sim + controller + recorder as separate processes);
* the messages lost in a realtime flight of ``--realtime-s`` (published by the simulator
  and the controller, against recorded), the simulator's late steps and the controller's
  commands per tick;
* the recorder's throughput: raw messages written per second by :class:`RecordingSink`
  alone (no DDS), and the rate it sustained in the lockstep flight;
* the wire codec against rclpy's messages: microseconds to encode and to decode one IMU sample;
* the executor throughput: messages per second from one publisher to one raw subscriber
  in one process, with the EventsExecutor and the SingleThreadedExecutor.

``--full-flight-s S`` also flies the Mini's full_flight (hover, FT-a, FT-b, cruise) for S s of sim
time beside each lockstep hover flight, alternated, and prints both factors and their medians,
then one realtime full flight (messages lost, late steps).

``--repeat N`` flies N lockstep flights and prints their factors and median; ``--sched
both`` alternates the nodes' scheduling policies (``other``, ``batch``: docs/nodes.md,
Scheduling) and prints a median for each. Uses ``ROS_DOMAIN_ID`` of the environment
(``--domain-id`` to set one) and temporary folders.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from thor_msgs_py import cdr, names, topics_ext
from thor_msgs_py.env import apply_ros_env
from thor_msgs_py.samples import ImuSample


#: The whole flight flown beside the hover (``--full-flight-s``): the Mini's full_flight scenario
#: (hover, FT-a, FT-b, cruise, orbit), its controller in the controller node.
FULL_FLIGHT = ("mini", "full_flight")


def _flight(out: Path, mode: str, duration: float, domain: int | None, sched: str = "auto",
            vehicle_scenario: tuple[str, str] | None = None) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "thor_msgs_py.launch", "flight", "--out", str(out), "--mode", mode,
           "--duration", str(duration), "--timeout", str(10 * duration + 60), "--sched", sched]
    if vehicle_scenario is not None:
        cmd += ["--vehicle", vehicle_scenario[0], "--scenario", vehicle_scenario[1]]
    if domain is not None:
        cmd += ["--domain-id", str(domain)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=apply_ros_env(dict(os.environ)))
    for line in proc.stdout.splitlines():
        if line.startswith("thor-launch summary "):
            return dict(json.loads(line[len("thor-launch summary "):]))
    raise RuntimeError(f"launcher failed (code {proc.returncode}): {proc.stderr.strip()[-500:]}")


def _lost(summary: dict[str, Any]) -> tuple[int, int, dict[str, int]]:
    published: dict[str, int] = defaultdict(int)
    for name in (topics_ext.NODE_SIM, topics_ext.NODE_CONTROLLER):
        for topic, n in (summary["nodes"].get(name) or {}).get("published", {}).items():
            published[topic] += n
    recorded = (summary["nodes"].get(topics_ext.NODE_RECORDER) or {}).get("recorded", {})
    lost = {t: n - recorded.get(t, 0) for t, n in published.items() if n != recorded.get(t, 0)}
    return sum(published.values()), sum(recorded.values()), lost


def cpu_line(summary: dict[str, Any]) -> str:
    """Process CPU per node after its start-up (imports, node creation) against its wall time, one line."""
    parts = []
    for name, node in summary["nodes"].items():
        if not node or "cpu_s" not in node:
            continue
        wall = node.get("wall_time_s") or float("nan")
        parts.append(f"{name} {node['cpu_s']:.2f} s ({100 * node['cpu_s'] / wall:.0f} % of {wall:.1f} s)")
    return "CPU per node after start-up (process CPU, % of the node's wall time): " + ", ".join(parts)


def per_tick_line(summary: dict[str, Any]) -> str:
    """CPU and context switches (all threads) per control tick of each node, one line."""
    ticks = summary["nodes"][topics_ext.NODE_SIM]["ticks"] or 1
    parts = [f"{name} {1e6 * node['cpu_s'] / ticks:.0f} us, {node.get('context_switches', 0) / ticks:.1f} switches"
             for name, node in summary["nodes"].items() if node and "cpu_s" in node]
    return "per control tick (CPU, context switches of all threads): " + ", ".join(parts)


def sink_throughput(n: int = 50_000) -> tuple[float, float]:
    """Raw IMU messages per second and MB/s written by the recorder core alone."""
    from thor_msgs_py.record import RecorderConfig, RecordingSink

    payload = cdr.encode(ImuSample(0, (0.1, 0.2, 31.0), (0.0, 0.0, 9.81)))
    with tempfile.TemporaryDirectory() as tmp:
        sink = RecordingSink(RecorderConfig(out=str(Path(tmp) / "bench")))
        t0 = time.perf_counter()
        for i in range(n):
            p = payload[:4] + (i // 1000).to_bytes(4, "little") + ((i % 1000) * 1_000_000).to_bytes(4, "little") \
                + payload[12:]
            sink.write(names.TOPIC_IMU, cdr.IMU, "header", p)
        sink.close()
        dt = time.perf_counter() - t0
    return n / dt, n * len(payload) / dt / 1e6


def codec_costs(n: int = 20_000) -> dict[str, float]:
    """Microseconds per IMU sample: to the wire and back, by the codec and by rclpy messages."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu

    from thor_msgs_py import convert

    s = ImuSample(123_456_789, (0.1, 0.2, 31.0), (0.0, 0.0, 9.81))
    wire = cdr.encode(s)

    def per_call(fn: Any) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - t0) / n * 1e6

    return {
        "codec encode (convert.to_wire)": per_call(lambda: convert.to_wire(s)),
        "rclpy message build + serialise (to_msg, serialize_message)": per_call(lambda: serialize_message(convert.to_msg(s))),
        "codec decode (convert.from_wire)": per_call(lambda: convert.from_wire(names.TOPIC_IMU, wire)),
        "rclpy deserialise + convert (deserialize_message, imu_from_msg)":
            per_call(lambda: convert.imu_from_msg(deserialize_message(wire, Imu))),
    }


def executor_throughput(n: int = 5000) -> dict[str, float]:
    """Messages per second through one raw subscription, per executor kind."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, QoSReliabilityPolicy
    from sensor_msgs.msg import Imu

    payload = cdr.encode(ImuSample(0, (0.1, 0.2, 31.0), (0.0, 0.0, 9.81)))
    out = {}
    for name, make in (("EventsExecutor", EventsExecutor), ("SingleThreadedExecutor", SingleThreadedExecutor)):
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        try:
            node = rclpy.create_node("bench_exec", context=ctx)
            got = [0]
            qos = QoSProfile(depth=n, reliability=QoSReliabilityPolicy.RELIABLE)
            pub = node.create_publisher(Imu, "/thor_bench/imu", qos)

            def cb(_msg: bytes) -> None:
                got[0] += 1

            node.create_subscription(Imu, "/thor_bench/imu", cb, qos, raw=True)
            ex = make(context=ctx)
            ex.add_node(node)
            deadline = time.monotonic() + 5
            while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            t0 = time.perf_counter()
            for _ in range(n):
                pub.publish(payload)
                ex.spin_once(timeout_sec=0.0)
            while got[0] < n and time.perf_counter() - t0 < 30:
                ex.spin_once(timeout_sec=0.01)
            out[name] = got[0] / (time.perf_counter() - t0)
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m thor_msgs_py.graph_bench", description=__doc__.split("\n")[0])
    p.add_argument("--lockstep-s", type=float, default=10.0, help="sim time of the lockstep flight, s")
    p.add_argument("--realtime-s", type=float, default=60.0, help="duration of the realtime flight, s")
    p.add_argument("--domain-id", type=int, default=None)
    p.add_argument("--sched", choices=("auto", "batch", "other", "both"), default="auto",
                   help="the launcher's --sched for the flights; both: alternate other and batch "
                        "lockstep flights (--repeat of each) and print the two medians")
    p.add_argument("--full-flight-s", type=float, default=0.0,
                   help="also fly the Mini's full_flight (hover, FT, cruise) for this sim time, s, beside each "
                        "lockstep hover flight (alternated, --repeat of each), print both factors and medians, "
                        "and one realtime full flight (0: not)")
    p.add_argument("--repeat", type=int, default=1,
                   help="lockstep flights to fly (their factors and the median are printed; the other "
                        "lockstep lines are of the last)")
    args = p.parse_args(argv)
    if not (args.lockstep_s > 0 and args.realtime_s > 0):
        print("graph_bench: --lockstep-s and --realtime-s must be > 0", file=sys.stderr)
        return 2
    if args.repeat < 1:
        print("graph_bench: --repeat must be >= 1", file=sys.stderr)
        return 2
    import thor_msgs_py.env  # noqa: F401  (before rclpy in executor_throughput)

    with tempfile.TemporaryDirectory(prefix="thor_graph_bench_") as tmp:
        policies = ("other", "batch") if args.sched == "both" else (args.sched,)
        factors: dict[str, list[float]] = {s: [] for s in policies}
        chosen: dict[str, list[str]] = {s: [] for s in policies}  # what the launcher chose, per flight
        full: list[float] = []
        full_ls: dict[str, Any] | None = None
        for k in range(args.repeat):
            for sched in policies:  # alternated, so that a change of load hits both alike
                ls = _flight(Path(tmp) / f"lockstep{k}_{sched}", "lockstep", args.lockstep_s, args.domain_id, sched)
                factors[sched].append(ls["nodes"][topics_ext.NODE_SIM]["sim_time_factor"])
                chosen[sched].append(ls["sched_policy"])
            if args.full_flight_s > 0:
                full_ls = _flight(Path(tmp) / f"full{k}", "lockstep", args.full_flight_s, args.domain_id,
                                  policies[0], FULL_FLIGHT)
                full.append(full_ls["nodes"][topics_ext.NODE_SIM]["sim_time_factor"])
        if full and full_ls is not None:
            hover = factors[policies[0]]
            print(f"lockstep sim-time factor, hover (--vehicle spartan --scenario hover, {args.lockstep_s:g} s) "
                  f"and full flight (--vehicle {FULL_FLIGHT[0]} --scenario {FULL_FLIGHT[1]}, {args.full_flight_s:g} s), "
                  f"{len(full)} of each alternated: hover " + ", ".join(f"{f:.2f}" for f in hover)
                  + f" (median {statistics.median(hover):.2f}); full flight " + ", ".join(f"{f:.2f}" for f in full)
                  + f" (median {statistics.median(full):.2f})")
            print("full flight lockstep " + per_tick_line(full_ls))
            pub, got, lost = _lost(full_ls)
            print(f"full flight lockstep: {pub} messages published, {got} recorded, lost {lost or 0}; command timeouts "
                  f"{full_ls['nodes'][topics_ext.NODE_SIM]['command_timeouts']}")
        for sched, fs in factors.items():
            if args.repeat > 1 or len(policies) > 1:
                print(f"lockstep sim-time factor of {args.repeat} flights (--sched {sched}, nodes "
                      f"{'/'.join(sorted(set(chosen[sched])))}): " + ", ".join(f"{f:.2f}" for f in fs)
                      + f"; median {statistics.median(fs):.2f}, min {min(fs):.2f}, max {max(fs):.2f}")
        sim = ls["nodes"][topics_ext.NODE_SIM]
        rec = ls["nodes"][topics_ext.NODE_RECORDER]
        pub, got, lost = _lost(ls)
        print(f"lockstep: {sim['sim_time_s']:.1f} s sim in {sim['flight_wall_s']:.2f} s wall: sim-time factor "
              f"{sim['sim_time_factor']:.2f}; command timeouts {sim['command_timeouts']}; "
              f"{pub} messages published, {got} recorded, lost {lost or 0}")
        print(f"recorder in the lockstep flight: {got / sim['flight_wall_s']:.0f} messages/s "
              f"({rec['bytes'] / sim['flight_wall_s'] / 1e6:.2f} MB/s) sustained")
        print(f"lockstep simulator: {1e6 * sim['flight_cpu_s'] / sim['ticks']:.0f} us CPU and "
              f"{1e6 * sim['command_wait_s'] / sim['ticks']:.0f} us waiting for the command per control tick")
        print("lockstep " + cpu_line(ls))
        print("lockstep " + per_tick_line(ls))
        print(f"lockstep nodes' scheduling policy (last flight): " + ", ".join(
            f"{name} {node.get('sched_policy', '?')}" for name, node in ls["nodes"].items() if node))
        rt = _flight(Path(tmp) / "realtime", "realtime", args.realtime_s, args.domain_id,
                     "auto" if args.sched == "both" else args.sched)
        sim = rt["nodes"][topics_ext.NODE_SIM]
        ctl = rt["nodes"][topics_ext.NODE_CONTROLLER]
        pub, got, lost = _lost(rt)
        print(f"realtime {sim['sim_time_s']:.1f} s (wall {sim['flight_wall_s']:.2f} s): {pub} messages published, "
              f"{got} recorded, lost {pub - got} {lost or ''}; late steps {sim['late_steps']} "
              f"(max lag {sim.get('max_lag_ms', float('nan')):.1f} ms); "
              f"commands {ctl['computed']} for {sim['ticks']} ticks (skipped {ctl['skipped_ticks']})")
        print("realtime " + cpu_line(rt))
        if args.full_flight_s > 0:
            rt = _flight(Path(tmp) / "realtime_full", "realtime", args.full_flight_s, args.domain_id,
                         "auto" if args.sched == "both" else args.sched, FULL_FLIGHT)
            sim = rt["nodes"][topics_ext.NODE_SIM]
            ctl = rt["nodes"][topics_ext.NODE_CONTROLLER]
            pub, got, lost = _lost(rt)
            print(f"realtime full flight {sim['sim_time_s']:.1f} s (wall {sim['flight_wall_s']:.2f} s): {pub} messages "
                  f"published, {got} recorded, lost {pub - got} {lost or ''}; late steps {sim['late_steps']} "
                  f"(max lag {sim.get('max_lag_ms', float('nan')):.1f} ms); "
                  f"commands {ctl['computed']} for {sim['ticks']} ticks (skipped {ctl['skipped_ticks']})")
    rate, mb = sink_throughput()
    print(f"recorder core alone: {rate:.0f} raw messages/s ({mb:.1f} MB/s of IMU payloads)")
    for name, us in codec_costs().items():
        print(f"one IMU sample, {name}: {us:.1f} us")
    for name, r in executor_throughput().items():
        print(f"one process, 1 publisher -> 1 raw subscriber, {name}: {r:.0f} messages/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
