"""``thor-launch``: start the THOR graph as separate OS processes, supervise it, stop it in order.

``thor-launch flight --vehicle spartan --duration 10 --out bags/x --mode lockstep`` starts

1. the recorder (``thor_msgs_py.record``) writing ``--out``,
2. the simulator node (``thor_dynamics.sim_node``),
3. the controller node (``thor_control.controller_node``),

and with ``--sequencer`` also

4. the FT sequencer node (``thor_transition.sequencer_node``), the controller following its
   setpoints (``follow_sequencer:=true``),

each in its own process and session (a Ctrl-C on the terminal reaches the launcher only,
which decides the order), with the DDS environment of :mod:`thor_msgs_py.env`
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, receiving sockets on 127.0.0.1).
The simulator starts its flight once the recorder and the controller are matched.

The ROS domain (:mod:`thor_msgs_py.domain`): before any node starts, the launcher claims
one that no other process on this machine is on: ``ROS_DOMAIN_ID`` (0 if unset) if free,
else the first free of 215-232, 1-101, said in one line. An explicit ``--domain-id`` in use
is refused in one line (exit 2) unless ``--allow-busy-domain``.

The flight id (:mod:`thor_msgs_py.flight`, ``--flight-id``, default a fresh one): every node
gets it; the simulator flies only commands of this flight (and none stamped after its newest
tick), the controller and the sequencer take only this flight's ticks and setpoints.

Supervision: a node that dies is reported with its exit code (``thor_controller exited
with code -9``); the simulator takes a controller that stops answering as lost and its
fail-safe ends the flight (exit 5). The flight is over when the simulator exits or on
SIGINT/SIGTERM to the launcher. Shutdown order: simulator, controller, sequencer, then,
after ``--drain`` s, the recorder (last, so that it loses nothing); each gets SIGINT, then
SIGKILL after ``--kill-after`` s. The nodes die with the launcher: a SIGKILLed launcher's
nodes get SIGTERM from the kernel (:func:`thor_msgs_py.env.die_with_parent`) and stop as
on SIGINT, the recorder closing its recording.

Logs and summaries go to ``<out>.logs/`` (``*.log``, ``*_summary.json``, ``pids.json``);
the launcher prints one line per fault found in the nodes' summaries (``thor-launch: fault:
...``) and one JSON line ``thor-launch summary {...}`` at the end.

Exit codes: 0 the flight ran and every node closed cleanly; 1 a node failed or was killed
(the fail-safe ended the flight); 2 bad arguments (a busy ``--domain-id`` too).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from thor_msgs_py.cli_args import non_negative, positive, rt_priority
from thor_msgs_py.domain import DomainBusy, claim_domain
from thor_msgs_py.env import NETWORK_ENV, PARENT_ENV, REALTIME_PRIORITY, SCHED_ENV, apply_ros_env
from thor_msgs_py.flight import check_flight_id, new_flight_id
from thor_msgs_py.topics_ext import NODE_CONTROLLER, NODE_RECORDER, NODE_SEQUENCER, NODE_SIM

#: The recorder's default chunk (thor_msgs_py.record.RECORDER_CHUNK_SIZE; not imported: rclpy).
DEFAULT_CHUNK_SIZE = 256 * 1024


@dataclass
class Child:
    """One supervised process."""

    name: str
    cmd: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    log: IO[bytes] | None = None
    returncode: int | None = None
    reported: bool = False
    stopped_by_us: bool = False
    events: list[str] = field(default_factory=list)

    def start(self, env: dict[str, str]) -> None:
        self.log = open(self.log_path, "wb")
        # PARENT_ENV: the node ends with this launcher, even a SIGKILLed one (env.die_with_parent).
        self.proc = subprocess.Popen(self.cmd, stdout=self.log, stderr=subprocess.STDOUT,
                                     env={**env, PARENT_ENV: str(os.getpid())}, start_new_session=True)

    def poll(self) -> int | None:
        if self.proc is not None and self.returncode is None:
            self.returncode = self.proc.poll()
        return self.returncode

    def stop(self, kill_after_s: float) -> int | None:
        """SIGINT, wait up to ``kill_after_s``, then SIGKILL. Returns the exit code."""
        if self.proc is None:
            return None
        if self.poll() is None:
            self.stopped_by_us = True
            self.proc.send_signal(signal.SIGINT)
            try:
                self.returncode = self.proc.wait(timeout=kill_after_s)
            except subprocess.TimeoutExpired:
                self.events.append(f"did not stop within {kill_after_s} s of SIGINT: SIGKILL")
                self.proc.kill()
                self.returncode = self.proc.wait()
        if self.log is not None:
            self.log.close()
            self.log = None
        return self.returncode


def _ros_args(params: dict[str, Any]) -> list[str]:
    out: list[str] = []
    for k, v in params.items():
        if isinstance(v, (list, tuple)) and not v:
            continue  # the declared default is empty; '[]' has no element type to parse
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, (list, tuple)):
            text = json.dumps([str(x) for x in v])
        elif isinstance(v, str):
            # always quoted: rcl's parameter parser reads '1e5' as the DOUBLE 100000.0 where
            # PyYAML (YAML 1.1) reads a string, so no PyYAML check can tell; a random hex flight
            # id of digits and one 'e' arrived as a DOUBLE and the nodes refused it
            text = json.dumps(v)
        else:
            text = repr(v)
        out += ["-p", f"{k}:={text}"]
    return out


def build_children(args: argparse.Namespace) -> list[Child]:
    """The processes of a flight, in start order (recorder, simulator, [sequencer,] controller)."""
    out = Path(args.out)
    logs = Path(str(out) + ".logs")
    logs.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    common_model = {"vehicle": args.vehicle, "scenario": args.scenario, "disable": args.disable or [],
                    "ground_effect": args.ground_effect}
    extra_file = ["--params-file", args.params_file] if args.params_file else []
    flight = {"flight_id": args.flight_id} if args.flight_id else {}
    sim_params = {**common_model, "seed": args.seed, "mode": args.mode, "duration_s": float(args.duration),
                  "extra_physics": args.extra_physics or [], "command_timeout_s": args.command_timeout,
                  "sensor_noise": not args.no_noise, "min_subscribers": 0 if args.no_record else 1,
                  "failsafe_s": float(args.failsafe), "realtime_priority": args.realtime_priority, **flight,
                  "summary_file": str(logs / "sim_summary.json")}
    ctl_params = {**common_model, "controller": args.controller,
                  "sensor_qos": "reliable" if args.mode == "lockstep" else "best_effort",
                  "min_subscribers": 0 if args.no_record else 1, **flight,
                  "summary_file": str(logs / "controller_summary.json")}
    if args.sequencer:
        ctl_params.update(follow_sequencer=True, sequencer_min_subscribers=0 if args.no_record else 1)
    seq_params = {"vehicle": args.vehicle, "target_heading_rad": float(args.target_heading),
                  "request_transition_at_s": float(args.request_transition_at),
                  "request_back_transition_at_s": float(args.request_back_transition_at),
                  "sensor_qos": "reliable" if args.mode == "lockstep" else "best_effort",
                  "min_subscribers": 0 if args.no_record else 1, **flight,
                  "summary_file": str(logs / "sequencer_summary.json")}
    if args.ft_table:
        seq_params["table"] = args.ft_table
    rec_params = {"out": str(out), "chunk_size": args.chunk_size, "summary_file": str(logs / "recorder_summary.json")}
    if args.topics:
        rec_params["topics"] = args.topics
    children: list[Child] = []

    def module(name: str, mod: str) -> list[str]:
        prof = ["-m", "cProfile", "-o", str(logs / f"{name}.prof")] if getattr(args, "profile", False) else []
        return [py, *prof, "-m", mod]

    if not args.no_record:
        children.append(Child(NODE_RECORDER, [*module(NODE_RECORDER, "thor_msgs_py.record"), "--ros-args",
                                              *_ros_args(rec_params)], logs / "recorder.log"))
    children.append(Child(NODE_SIM, [*module(NODE_SIM, "thor_dynamics.sim_node"), "--ros-args", *extra_file,
                                     *_ros_args(sim_params)], logs / "sim.log"))
    if args.sequencer:
        children.append(Child(NODE_SEQUENCER, [*module(NODE_SEQUENCER, "thor_transition.sequencer_node"), "--ros-args",
                                               *extra_file, *_ros_args(seq_params)], logs / "sequencer.log"))
    children.append(Child(NODE_CONTROLLER, [*module(NODE_CONTROLLER, "thor_control.controller_node"), "--ros-args",
                                            *extra_file, *_ros_args(ctl_params)], logs / "controller.log"))
    return children


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _last_lines(path: Path, n: int = 3) -> str:
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
    except OSError:
        return ""
    return " | ".join(lines[-n:])


def _report(c: Child, ok_codes: tuple[int, ...]) -> None:
    """Print once that ``c`` ended, with its code and last log lines, unless the code is ok."""
    code = c.poll()
    if code is None or c.reported:
        return
    c.reported = True
    if code in ok_codes:
        return
    how = " after SIGINT from the launcher" if c.stopped_by_us else ""
    detail = _last_lines(c.log_path)
    print(f"thor-launch: {c.name} exited with code {code}{how}" + (f": {detail}" if detail else ""),
          file=sys.stderr, flush=True)


def run_flight(args: argparse.Namespace) -> int:
    """Start, supervise and stop the graph of a flight; see the module docstring."""
    out = Path(args.out)
    if not args.no_record and out.exists() and (not out.is_dir() or any(out.iterdir())):
        print(f"thor-launch: --out {out}: exists and is not an empty folder; a recording is never "
              "overwritten", file=sys.stderr)
        return 2
    env = dict(os.environ)
    if args.network:
        env[NETWORK_ENV] = "1"
        print("thor-launch: --network: DDS discovery on the subnet, UDP on every interface", flush=True)
    apply_ros_env(env)
    try:
        base = int(env.get("ROS_DOMAIN_ID", "0") or 0)
    except ValueError:
        print(f"thor-launch: ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID')!r}: not a domain id", file=sys.stderr)
        return 2
    try:
        claim = claim_domain(args.domain_id, base, allow_busy=args.allow_busy_domain)
    except DomainBusy as exc:
        print(f"thor-launch: {exc}", file=sys.stderr)
        return 2
    try:
        return _fly(args, out, env, claim)
    finally:
        claim.release()


def _fly(args: argparse.Namespace, out: Path, env: dict[str, str], claim: Any) -> int:
    env["ROS_DOMAIN_ID"] = str(claim.domain_id)
    print(f"thor-launch: ROS {claim.note}; flight id {args.flight_id or '(none)'}", flush=True)
    busy = busy_cores() if args.sched == "auto" and args.mode == "lockstep" else None
    sched, sched_why = sched_policy_for(args.sched, args.mode, busy)
    env[SCHED_ENV] = sched
    print(f"thor-launch: nodes scheduled {sched} ({sched_why})", flush=True)
    children = build_children(args)
    logs = children[0].log_path.parent
    stop: dict[str, int | None] = {"signal": None}

    def _stop(signum: int, _frame: Any) -> None:
        stop["signal"] = signum

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    by_name = {c.name: c for c in children}
    sim = by_name[NODE_SIM]
    t0 = time.monotonic()
    try:
        for c in children:
            c.start(env)
        (logs / "pids.json").write_text(json.dumps({c.name: c.proc.pid for c in children if c.proc}),
                                        encoding="utf-8")
        while stop["signal"] is None:
            for c in children:
                _report(c, ok_codes=(0,) if c is sim else ())
            if sim.returncode is not None:
                break
            if args.timeout and time.monotonic() - t0 > args.timeout:
                print(f"thor-launch: the flight did not end within --timeout {args.timeout} s", file=sys.stderr)
                break
            time.sleep(0.05)
    finally:
        # Stop in an order that loses nothing: the producers first, the recorder last.
        for name in (NODE_SIM, NODE_CONTROLLER, NODE_SEQUENCER):
            if name in by_name:
                by_name[name].stop(args.kill_after)
        rec = by_name.get(NODE_RECORDER)
        if rec is not None:
            drain_end = time.monotonic() + args.drain
            while rec.poll() is None and time.monotonic() < drain_end:
                time.sleep(0.05)
            rec.stop(args.kill_after)
        for c in children:
            # A node we stopped should exit 0; one that died on its own is reported as such.
            _report(c, ok_codes=(0,))
        for s, h in old.items():
            signal.signal(s, h)
    nodes = {name: _read_json(logs / f"{stem}_summary.json")
             for name, stem in ((NODE_SIM, "sim"), (NODE_CONTROLLER, "controller"),
                                (NODE_SEQUENCER, "sequencer"), (NODE_RECORDER, "recorder"))
             if name in by_name}
    found = faults(nodes)
    for line in found:
        print(f"thor-launch: fault: {line}", file=sys.stderr, flush=True)
    summary = {
        "out": str(out), "domain_id": claim.domain_id, "domain": claim.note, "flight_id": args.flight_id,
        "sched_policy": sched, "sched_reason": sched_why,
        "stopped_by_signal": stop["signal"],
        "exit_codes": {c.name: c.returncode for c in children},
        "events": {c.name: c.events for c in children if c.events},
        "faults": found,
        "wall_time_s": time.monotonic() - t0,
        "nodes": nodes,
        "logs": str(logs),
    }
    (logs / "launch_summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    print("thor-launch summary " + json.dumps(summary), flush=True)
    clean = all(c.returncode == 0 and not c.events for c in children)
    return 0 if clean else 1


def faults(nodes: dict[str, Any]) -> list[str]:
    """One sentence per fault the nodes' summaries hold: a lost controller and its fail-safe,
    rejected commands, command timeouts, a slow plug-in, another flight's messages, a reader
    the simulator could not wait for, messages lost before they reached the recorder."""
    out: list[str] = []
    sim = nodes.get(NODE_SIM) or {}
    if sim.get("controller_lost_at_s") is not None:
        out.append(f"controller lost at t = {sim['controller_lost_at_s']:.3f} s ({sim.get('controller_lost_reason')}); "
                   f"fail-safe: motors cut, the flight ended at t = {sim.get('sim_time_s', 0.0):.3f} s")
    rejected = sim.get("rejected_commands") or {}
    if rejected:
        why = {"foreign": "of another flight", "ahead": "stamped after the newest tick"}
        out.append(f"the simulator rejected {sum(rejected.values())} /thor/actuators commands ("
                   + ", ".join(f"{n} {why.get(k, k)}" for k, n in sorted(rejected.items())) + "); none was flown")
    if sim.get("command_timeouts"):
        out.append(f"{sim['command_timeouts']} command timeouts (ticks flown on the previous command)")
    out += [f"simulator: {w}" for w in sim.get("warnings") or []]
    gate_timeouts = (sim.get("ack_gate") or {}).get("timeouts") or {}
    if gate_timeouts:
        out.append("a reliable reader did not catch up within ack_timeout_s ("
                   + ", ".join(f"{t} {n}x" for t, n in sorted(gate_timeouts.items()))
                   + "): the simulator ran on, messages may be missing from it")
    lost = (nodes.get(NODE_RECORDER) or {}).get("lost") or {}
    if any(lost.values()):
        out.append("the recorder lost " + ", ".join(f"{n} {t}" for t, n in sorted(lost.items()) if n)
                   + " messages before they reached it (not in the recording)")
    for name in (NODE_CONTROLLER, NODE_SEQUENCER):
        foreign = (nodes.get(name) or {}).get("foreign") or {}
        if foreign:
            out.append(f"{name} ignored " + ", ".join(f"{n} {k}" for k, n in sorted(foreign.items()))
                       + " of another flight")
    return out


#: ``--sched auto`` in lockstep picks ``other`` when other work (nice'd or not) keeps more
#: than this many cores busy before the flight (:func:`busy_cores`): a woken SCHED_BATCH
#: thread does not preempt it (docs/nodes.md, Scheduling).
BUSY_CORES_FOR_OTHER = 0.3


def busy_cores(interval_s: float = 0.3, stat: "str | os.PathLike[str]" = "/proc/stat") -> float | None:
    """Cores kept busy (user, nice, system, irq time; idle and iowait excluded) over
    ``interval_s``, from ``/proc/stat``; None where it cannot be read."""
    def sample() -> tuple[int, int] | None:
        try:
            with open(stat, encoding="ascii") as f:
                fields = [int(v) for v in f.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        if len(fields) < 7:
            return None
        user, nice, system, _idle, _iowait, irq, softirq = fields[:7]
        return user + nice + system + irq + softirq, sum(fields[:8])
    a = sample()
    time.sleep(interval_s)
    b = sample()
    if a is None or b is None or b[1] <= a[1]:
        return None
    return (b[0] - a[0]) / (b[1] - a[1]) * (os.cpu_count() or 1)


def sched_policy_for(choice: str, mode: str, busy: float | None = 0.0) -> tuple[str, str]:
    """The nodes' scheduling policy for ``--sched`` and why.

    ``auto``: ``batch`` in lockstep, where the graph is CPU-bound and a thread woken by a
    message should not preempt the one computing, unless ``busy`` (:func:`busy_cores`) says
    that other work holds the cores; ``other`` in realtime, where the
    simulator's 1 ms steps must start on time.
    """
    if choice != "auto":
        return choice, "--sched " + choice
    if mode != "lockstep":
        return "other", "auto: realtime"
    if busy is not None and busy > BUSY_CORES_FOR_OTHER:
        return "other", f"auto: lockstep, but {busy:.1f} cores busy with other work"
    return "batch", "auto: lockstep" + (f" ({busy:.1f} cores busy with other work)" if busy else "")


def _finite(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return v


def _flight_id(text: str) -> str:
    try:
        return check_flight_id(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _domain(text: str) -> int:
    v = int(text)
    if not 0 <= v <= 232:
        raise argparse.ArgumentTypeError(f"must be in 0..232, got {text}")
    return v


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="thor-launch", description="Start the THOR node graph.")
    sub = p.add_subparsers(dest="command", required=True)
    f = sub.add_parser("flight", help="simulator + controller + recorder")
    f.add_argument("--vehicle", default="spartan", help="spartan, mini or a vehicle YAML")
    f.add_argument("--scenario", default="hover", help="scenario (start state, schedule)")
    f.add_argument("--duration", type=positive, default=10.0, help="sim time, s")
    f.add_argument("--out", required=True, help="recording to create (rosbag2 folder or .mcap)")
    f.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--controller", default="", help="controller factory 'package.module:factory'")
    f.add_argument("--extra-physics", action="append", help="extra force/torque model (repeatable)")
    f.add_argument("--disable", action="append", help="model effect to switch off (repeatable)")
    f.add_argument("--ground-effect", default="cheeseman_bennett")
    f.add_argument("--no-noise", action="store_true", help="sensors without noise")
    f.add_argument("--domain-id", type=_domain, default=None,
                   help="ROS domain of every node; refused if in use on this machine (default: ROS_DOMAIN_ID, "
                        "else a free one)")
    f.add_argument("--allow-busy-domain", action="store_true",
                   help="fly on --domain-id even if other DDS participants are on it")
    f.add_argument("--flight-id", type=_flight_id, default=None,
                   help="this flight's id in every command, tick and setpoint (default: a fresh one; '' none)")
    f.add_argument("--failsafe", type=non_negative, default=1.0,
                   help="s of sim time flown with the motors cut after the controller is lost, then the end")
    f.add_argument("--network", action="store_true",
                   help="a real multi-machine setup: DDS discovery on the subnet, UDP on every interface "
                        "(default: this machine only, sockets on 127.0.0.1)")
    f.add_argument("--params-file", default=None, help="ros__parameters YAML passed to the sim and controller")
    f.add_argument("--topics", action="append", help="topic pattern to record (repeatable; default /thor/** and /clock)")
    f.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE, help="recorder MCAP chunk size, bytes")
    f.add_argument("--command-timeout", type=positive, default=1.0, help="lockstep command timeout, s")
    f.add_argument("--no-record", action="store_true", help="no recorder")
    f.add_argument("--drain", type=non_negative, default=0.5, help="s between stopping the controller and the recorder")
    f.add_argument("--kill-after", type=positive, default=10.0, help="s from SIGINT to SIGKILL of a node")
    f.add_argument("--timeout", type=non_negative, default=0.0, help="end the flight after this wall time, s (0: none)")
    f.add_argument("--sequencer", action="store_true",
                   help="also start the FT sequencer node; the controller follows its setpoints")
    f.add_argument("--target-heading", type=_finite, default=math.pi / 2,
                   help="--sequencer: cruise heading, rad, paper convention (0 = north, clockwise)")
    f.add_argument("--request-transition-at", type=_finite, default=-1.0,
                   help="--sequencer: request the transition at this sim time, s (< 0: never)")
    f.add_argument("--request-back-transition-at", type=_finite, default=-1.0,
                   help="--sequencer: request the planned back transition (cruise -> hover) at this sim time, s "
                        "(< 0: never; refused outside CRUISE)")
    f.add_argument("--sched", choices=("auto", "batch", "other"), default="auto",
                   help="the nodes' scheduling policy (THOR_SCHED_POLICY); auto: batch in lockstep, "
                        "other in realtime (docs/nodes.md, Scheduling)")
    f.add_argument("--realtime-priority", type=rt_priority, default=REALTIME_PRIORITY, metavar="0..99",
                   help="realtime: the simulator's stepping thread in SCHED_FIFO at this priority where the "
                        f"process may set one (default {REALTIME_PRIORITY}; 0: never; docs/nodes.md, Realtime)")
    f.add_argument("--profile", action="store_true",
                   help="run each node under cProfile, writing <out>.logs/<node>.prof (for pstats / snakeviz)")
    f.add_argument("--ft-table", default="", help="--sequencer: FT-b table .npz ('' = the vehicle's shipped one)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``thor-launch``."""
    args = parser().parse_args(None if argv is None else list(argv))
    if args.flight_id is None:
        args.flight_id = new_flight_id()
    if args.allow_busy_domain and args.domain_id is None:
        print("thor-launch: --allow-busy-domain: only with --domain-id (without it a free domain is picked)",
              file=sys.stderr)
        return 2
    if args.params_file and not Path(args.params_file).is_file():
        print(f"thor-launch: --params-file {args.params_file}: no such file", file=sys.stderr)
        return 2
    if not args.sequencer and (args.ft_table or args.request_transition_at >= 0):
        print("thor-launch: --ft-table / --request-transition-at: only with --sequencer", file=sys.stderr)
        return 2
    if abs(args.target_heading) > 2 * math.pi:
        print(f"thor-launch: --target-heading {args.target_heading}: must be within [-2 pi, 2 pi] rad",
              file=sys.stderr)
        return 2
    if args.ft_table and not Path(args.ft_table).is_file():
        print(f"thor-launch: --ft-table {args.ft_table}: no such file", file=sys.stderr)
        return 2
    if args.chunk_size < 1024:
        print(f"thor-launch: --chunk-size {args.chunk_size}: must be at least 1024 bytes", file=sys.stderr)
        return 2
    return run_flight(args)


if __name__ == "__main__":
    sys.exit(main())
