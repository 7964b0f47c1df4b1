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
then one realtime full flight (messages lost, late steps), and the late steps of a lone 1 kHz
thread over as long (:mod:`thor_msgs_py.jitter`: the machine's own stalls, no node running).

``--realtime-ab`` alternates realtime flights with the simulator's stepping thread fair-scheduled
and in ``SCHED_FIFO`` (``--realtime-priority``), ``--repeat`` of each, and prints their late steps.

``--repeat N`` flies N lockstep flights and prints their factors and median; ``--sched
both`` alternates the nodes' scheduling policies (``other``, ``batch``: docs/nodes.md,
Scheduling) and prints a median for each; ``--flight-id-ab`` alternates flights without a
flight id (``--flight-id ''``: no sender checks) and with the launcher's (the default) and
prints a median for each; ``--transports-ab`` the same for Fast DDS's built-in transports
(the profile without its transports) against the profile's. Uses ``ROS_DOMAIN_ID`` of the environment (``--domain-id`` to set
one; the launcher moves off a busy one) and temporary folders.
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
from thor_msgs_py.env import REALTIME_PRIORITY, apply_ros_env
from thor_msgs_py.samples import ImuSample


#: The whole flight flown beside the hover (``--full-flight-s``): the Mini's full_flight scenario
#: (hover, FT-a, FT-b, cruise, orbit), its controller in the controller node.
FULL_FLIGHT = ("mini", "full_flight")


def _flight(out: Path, mode: str, duration: float, domain: int | None, sched: str = "auto",
            extra: tuple[str, ...] = (), env: dict[str, str] | None = None,
            vehicle_scenario: tuple[str, str] | None = None) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "thor_msgs_py.launch", "flight", "--out", str(out), "--mode", mode,
           "--duration", str(duration), "--timeout", str(10 * duration + 60), "--sched", sched, *extra]
    if vehicle_scenario is not None:
        cmd += ["--vehicle", vehicle_scenario[0], "--scenario", vehicle_scenario[1]]
    if domain is not None:
        cmd += ["--domain-id", str(domain)]
    udp0 = _udp_datagrams_received()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=apply_ros_env({**os.environ, **(env or {})}))
    udp1 = _udp_datagrams_received()
    for line in proc.stdout.splitlines():
        if line.startswith("thor-launch summary "):
            summary = dict(json.loads(line[len("thor-launch summary "):]))
            summary["udp_datagrams"] = None if udp0 is None or udp1 is None else udp1 - udp0
            return summary
    raise RuntimeError(f"launcher failed (code {proc.returncode}): {proc.stderr.strip()[-500:]}")


def _udp_datagrams_received() -> int | None:
    """UDP datagrams this machine has received (``/proc/net/snmp``), None where unreadable."""
    try:
        with open("/proc/net/snmp", encoding="ascii") as f:
            rows = [line.split() for line in f if line.startswith("Udp:")]
        return int(rows[1][rows[0].index("InDatagrams")])
    except (OSError, IndexError, ValueError):
        return None


def _lost(summary: dict[str, Any]) -> tuple[int, int, dict[str, int]]:
    published: dict[str, int] = defaultdict(int)
    for name in (topics_ext.NODE_SIM, topics_ext.NODE_CONTROLLER):
        for topic, n in (summary["nodes"].get(name) or {}).get("published", {}).items():
            published[topic] += n
    recorded = (summary["nodes"].get(topics_ext.NODE_RECORDER) or {}).get("recorded", {})
    lost = {t: n - recorded.get(t, 0) for t, n in published.items() if n != recorded.get(t, 0)}
    return sum(published.values()), sum(recorded.values()), lost


def realtime_line(summary: dict[str, Any]) -> str:
    """A realtime flight's messages lost, the simulator's late steps and stalls, its stepping
    thread's scheduling and the controller's commands, one line."""
    sim = summary["nodes"][topics_ext.NODE_SIM]
    ctl = summary["nodes"][topics_ext.NODE_CONTROLLER]
    pub, got, lost = _lost(summary)
    prio, slice_ms = sim.get("realtime_priority"), sim.get("wakeup_slice_ms")
    how = (f"SCHED_FIFO {prio}" if prio is not None else
           "fair scheduler" + ("" if slice_ms is None else f", {slice_ms:g} ms slice"))
    if sim.get("realtime_left_at_s") is not None:
        how += f", left SCHED_FIFO at {sim['realtime_left_at_s']:.2f} s"
    slow = ", ".join(f"{p['part']} {p['ms']:.1f} ms at {p['at_s']:.2f} s" for p in sim.get("slowest_parts", [])[:3])
    return (f"{sim['sim_time_s']:.1f} s (wall {sim['flight_wall_s']:.2f} s): {pub} messages published, "
            f"{got} recorded, lost {pub - got} {lost or ''}; late steps {sim['late_steps']} "
            f"in {sim.get('late_episodes', '?')} stalls (max lag {sim.get('max_lag_ms', float('nan')):.1f} ms); "
            f"stepping thread: {how}; commands {ctl['computed']} for {sim['ticks']} ticks "
            f"(skipped {ctl['skipped_ticks']}); longest parts of a step: {slow or 'none over 1 ms'}")


def cpu_line(summary: dict[str, Any]) -> str:
    """Process CPU per node after its start-up (imports, node creation) against its wall time, one line."""
    parts = []
    for name, node in summary["nodes"].items():
        if not node or "cpu_s" not in node:
            continue
        wall = node.get("wall_time_s") or float("nan")
        parts.append(f"{name} {node['cpu_s']:.2f} s ({100 * node['cpu_s'] / wall:.0f} % of {wall:.1f} s)")
    return "CPU per node after start-up (process CPU, % of the node's wall time): " + ", ".join(parts)


def gc_line(summary: dict[str, Any]) -> str:
    """Each node's garbage-collector passes during its run (after start-up), one line."""
    parts = []
    for name, node in summary["nodes"].items():
        if node and "gc" in node:
            parts.append(f"{name} " + ", ".join(f"{g} {v['passes']} (max {v['max_ms']:.1f} ms)"
                                                for g, v in node["gc"].items()) + f", {node['gc_frozen']} frozen")
    return "garbage-collector passes per node (count, longest): " + "; ".join(parts)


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


def checkpoint_costs(chunks: tuple[int, ...] = (100, 1000, 5000)) -> list[tuple[int, int, float]]:
    """What a recording's interim summary (rewritten after every chunk: a killed writer leaves a
    readable file) costs as chunks accumulate: (chunks, summary bytes, microseconds per chunk
    over the last 20 chunks: its 20 IMU messages, compression, the summary and the pwrite)."""
    from thor_msgs_py.recording import RecordingWriter

    payload = cdr.encode(ImuSample(0, (0.1, 0.2, 31.0), (0.0, 0.0, 9.81)))
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        writer = RecordingWriter(Path(tmp) / "c.mcap", chunk_size=20 * len(payload))
        i = 0

        def write() -> None:
            nonlocal i
            writer.write_raw(names.TOPIC_IMU, cdr.IMU, i * 2_000_000, payload)
            i += 1
        for target in chunks:
            while writer._interim.chunk_count < target - 20:
                write()
            t0 = time.perf_counter()
            while writer._interim.chunk_count < target:
                write()
            dt = (time.perf_counter() - t0) / 20
            out.append((target, len(writer._interim.tail(writer._sink.tell())), dt * 1e6))
        writer.close()
    return out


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
    p.add_argument("--flight-id-ab", action="store_true",
                   help="alternate lockstep flights without a flight id and with one (--repeat of each) and "
                        "print the two medians")
    p.add_argument("--transports-ab", action="store_true",
                   help="alternate lockstep flights with Fast DDS's built-in transports (the profile without "
                        "its transports, fastdds_profiles_network.xml) and the profile's loopback ones")
    p.add_argument("--full-flight-s", type=float, default=0.0,
                   help="also fly the Mini's full_flight (hover, FT, cruise) for this sim time, s, beside each "
                        "lockstep hover flight (alternated, --repeat of each), print both factors and medians, "
                        "and one realtime full flight (0: not)")
    p.add_argument("--realtime-ab", action="store_true",
                   help="also fly --repeat pairs of realtime flights (the full flight with --full-flight-s, else "
                        "the hover of --realtime-s), alternating the simulator's fair scheduling "
                        "(--realtime-priority 0) and SCHED_FIFO, and print each one's late steps")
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
        # (label, --sched, extra launcher arguments), alternated so that a change of load hits all alike
        Variant = tuple[str, str, tuple[str, ...], dict[str, str]]
        variants: list[Variant] = [(f"--sched {sched}", sched, (), {}) for sched in policies]
        if args.flight_id_ab:
            variants = [(f"{label}, {what}", sched, extra, env) for label, sched, _x, env in variants
                        for what, extra in (("no flight id", ("--flight-id", "")), ("flight id", ()))]
        if args.transports_ab:
            from thor_msgs_py.env import FASTDDS_PROFILES_NETWORK

            variants = [(f"{label}, {what}", sched, extra, {**env, **more}) for label, sched, extra, env in variants
                        for what, more in (("built-in transports", {"FASTRTPS_DEFAULT_PROFILES_FILE":
                                                                    str(FASTDDS_PROFILES_NETWORK)}),
                                           ("loopback transports", {}))]
        factors: dict[str, list[float]] = {v[0]: [] for v in variants}
        chosen: dict[str, list[str]] = {v[0]: [] for v in variants}  # what the launcher chose, per flight
        full: list[float] = []
        full_ls: dict[str, Any] | None = None
        for k in range(args.repeat):
            for i, (label, sched, extra, env) in enumerate(variants):
                ls = _flight(Path(tmp) / f"lockstep{k}_{i}", "lockstep", args.lockstep_s, args.domain_id, sched,
                             extra, env)
                factors[label].append(ls["nodes"][topics_ext.NODE_SIM]["sim_time_factor"])
                chosen[label].append(ls["sched_policy"])
            if args.full_flight_s > 0:
                _l0, s0, x0, e0 = variants[0]
                full_ls = _flight(Path(tmp) / f"full{k}", "lockstep", args.full_flight_s, args.domain_id, s0, x0, e0,
                                  FULL_FLIGHT)
                full.append(full_ls["nodes"][topics_ext.NODE_SIM]["sim_time_factor"])
        if full and full_ls is not None:
            hover = factors[variants[0][0]]
            print(f"lockstep sim-time factor, hover (--vehicle spartan --scenario hover, {args.lockstep_s:g} s) "
                  f"and full flight (--vehicle {FULL_FLIGHT[0]} --scenario {FULL_FLIGHT[1]}, {args.full_flight_s:g} s), "
                  f"{len(full)} of each alternated: hover " + ", ".join(f"{f:.2f}" for f in hover)
                  + f" (median {statistics.median(hover):.2f}); full flight " + ", ".join(f"{f:.2f}" for f in full)
                  + f" (median {statistics.median(full):.2f})")
            print("full flight lockstep " + per_tick_line(full_ls))
            pub, got, lost = _lost(full_ls)
            print(f"full flight lockstep: {pub} messages published, {got} recorded, lost {lost or 0}; command timeouts "
                  f"{full_ls['nodes'][topics_ext.NODE_SIM]['command_timeouts']}")
        for label, fs in factors.items():
            if args.repeat > 1 or len(variants) > 1:
                print(f"lockstep sim-time factor of {args.repeat} flights ({label}, nodes "
                      f"{'/'.join(sorted(set(chosen[label])))}): " + ", ".join(f"{f:.2f}" for f in fs)
                      + f"; median {statistics.median(fs):.2f}, min {min(fs):.2f}, max {max(fs):.2f}")
        sim = ls["nodes"][topics_ext.NODE_SIM]
        rec = ls["nodes"][topics_ext.NODE_RECORDER]
        pub, got, lost = _lost(ls)
        print(f"lockstep: {sim['sim_time_s']:.1f} s sim in {sim['flight_wall_s']:.2f} s wall: sim-time factor "
              f"{sim['sim_time_factor']:.2f}; command timeouts {sim['command_timeouts']}; "
              f"{pub} messages published, {got} recorded, lost {lost or 0}")
        print(f"UDP datagrams received on this machine during the lockstep flight (launch to exit): "
              f"{ls.get('udp_datagrams')} for {pub} messages published (the data goes by shared memory)")
        print(f"recorder in the lockstep flight: {got / sim['flight_wall_s']:.0f} messages/s "
              f"({rec['bytes'] / sim['flight_wall_s'] / 1e6:.2f} MB/s) sustained")
        print(f"lockstep simulator: {1e6 * sim['flight_cpu_s'] / sim['ticks']:.0f} us CPU and "
              f"{1e6 * sim['command_wait_s'] / sim['ticks']:.0f} us waiting for the command per control tick")
        print("lockstep " + cpu_line(ls))
        print("lockstep " + per_tick_line(ls))
        print(f"lockstep nodes' scheduling policy (last flight): " + ", ".join(
            f"{name} {node.get('sched_policy', '?')}" for name, node in ls["nodes"].items() if node))
        rt_sched = "auto" if args.sched == "both" else args.sched
        rt = _flight(Path(tmp) / "realtime", "realtime", args.realtime_s, args.domain_id, rt_sched)
        print("realtime " + realtime_line(rt))
        print("realtime " + cpu_line(rt))
        print("realtime " + gc_line(rt))
        if args.full_flight_s > 0:
            rt = _flight(Path(tmp) / "realtime_full", "realtime", args.full_flight_s, args.domain_id, rt_sched,
                         vehicle_scenario=FULL_FLIGHT)
            print("realtime full flight " + realtime_line(rt))
            print("realtime full flight " + gc_line(rt))
        if args.full_flight_s > 0 or args.realtime_ab:
            from thor_msgs_py.jitter import platform_stalls, stalls_line

            print("the machine itself, a lone 1 kHz thread (python -m thor_msgs_py.jitter): "
                  + stalls_line(platform_stalls(args.full_flight_s or args.realtime_s)))
        if args.realtime_ab:
            late: dict[str, list[int]] = {"fair": [], "SCHED_FIFO": []}
            for k in range(args.repeat):
                for what, prio in (("fair", "0"), ("SCHED_FIFO", str(REALTIME_PRIORITY))):
                    rt = _flight(Path(tmp) / f"realtime_ab{k}_{what}", "realtime", args.full_flight_s or args.realtime_s,
                                 args.domain_id, rt_sched, ("--realtime-priority", prio),
                                 vehicle_scenario=FULL_FLIGHT if args.full_flight_s > 0 else None)
                    late[what].append(rt["nodes"][topics_ext.NODE_SIM]["late_steps"])
                    print(f"realtime A/B {k + 1}, --realtime-priority {prio}: " + realtime_line(rt))
            print("realtime late steps per flight, alternated: " + "; ".join(
                f"{what} {', '.join(map(str, n))} (total {sum(n)})" for what, n in late.items()))
    rate, mb = sink_throughput()
    print(f"recorder core alone: {rate:.0f} raw messages/s ({mb:.1f} MB/s of IMU payloads)")
    for n, size, us in checkpoint_costs():
        print(f"recording interim summary after {n} chunks: {size / 1e3:.1f} kB; a chunk of 20 IMU messages "
              f"written, compressed and committed with it: {us:.0f} us")
    for name, us in codec_costs().items():
        print(f"one IMU sample, {name}: {us:.1f} us")
    for name, r in executor_throughput().items():
        print(f"one process, 1 publisher -> 1 raw subscriber, {name}: {r:.0f} messages/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
