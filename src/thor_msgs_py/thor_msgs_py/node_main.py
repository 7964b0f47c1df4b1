"""The ``main()`` shared by the nodes that spin until SIGINT/SIGTERM and print a summary."""
from __future__ import annotations

import gc
import json
import os
import signal
import sys
import time
from typing import Any, Callable, Sequence


def context_switches() -> int:
    """Context switches (voluntary and involuntary) of every thread of this process so far;
    0 where ``/proc`` does not have them. Threads that have ended are not counted."""
    total = 0
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return 0
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/status", encoding="ascii") as f:
                total += sum(int(line.split()[1]) for line in f if "ctxt_switches" in line)
        except (OSError, ValueError, IndexError):
            continue
    return total


def freeze_startup_objects() -> int:
    """Collect once, then move every object alive (imports, the node, its DDS entities) into
    the collector's permanent generation (:func:`gc.freeze`); return how many.

    Called by each node's ``main()`` once the node is built, before it spins. The start-up
    leaves some 50 000-75 000 tracked objects; without this, the collector walks all of them
    again in every full (generation 2) pass of the flight: 20-60 ms in the recorder, 0.1 s into
    a realtime flight (measured with :class:`GcPauses`, 2 shared cores under load), while the
    simulator's steps wait for a core. Frozen, a full pass walks only what the flight made.
    The thresholds stay CPython's: the flight's own young passes take 0.1-1.5 ms.
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


class GcPauses:
    """The garbage collector's passes from now on, per generation: count, total and longest
    wall time (:data:`gc.callbacks`; a pass that waits for a core counts that wait too)."""

    def __init__(self) -> None:
        self._start = 0.0
        self.passes = [0, 0, 0]
        self.total_s = [0.0, 0.0, 0.0]
        self.max_s = [0.0, 0.0, 0.0]
        gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._start = time.perf_counter()
            return
        g = info["generation"]
        dt = time.perf_counter() - self._start
        self.passes[g] += 1
        self.total_s[g] += dt
        self.max_s[g] = max(self.max_s[g], dt)

    def figures(self) -> dict[str, Any]:
        """``{"gen0": {"passes": n, "total_ms": .., "max_ms": ..}, "gen1": .., "gen2": ..}``."""
        return {f"gen{g}": {"passes": self.passes[g], "total_ms": 1e3 * self.total_s[g],
                            "max_ms": 1e3 * self.max_s[g]} for g in range(3)}


class ProcessUsage:
    """CPU, context switches and garbage-collector passes of this process from now on (after a
    node's start-up)."""

    def __init__(self) -> None:
        self.cpu0 = time.process_time()
        self.switches0 = context_switches()
        self.gc = GcPauses()

    def figures(self) -> dict[str, Any]:
        """``cpu_s`` (process CPU, every thread) and ``context_switches`` since creation,
        ``sched_policy``, the main thread's scheduling policy, ``gc_frozen``, the objects in
        the collector's permanent generation (:func:`freeze_startup_objects`), and ``gc``,
        the collector's passes since creation (:class:`GcPauses`)."""
        from thor_msgs_py.env import sched_policy_name

        return {"cpu_s": time.process_time() - self.cpu0,
                "context_switches": context_switches() - self.switches0,
                "sched_policy": sched_policy_name(),
                "gc_frozen": gc.get_freeze_count(), "gc": self.gc.figures()}


def schedule_or_say_why(prog: str) -> bool:
    """What a node's ``main()`` does first, before ``rclpy.init``:
    :func:`thor_msgs_py.env.die_with_parent` (started by the launcher: end with it) and
    :func:`thor_msgs_py.env.apply_scheduling`. False after one line
    ``<prog>: <what is wrong>`` on stderr (the caller exits 2)."""
    from thor_msgs_py.env import apply_scheduling, die_with_parent

    try:
        die_with_parent()
        apply_scheduling()
    except (ValueError, OSError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return False
    return True


#: Wall time of one :func:`spin_batch`, s: how soon a node's main loop sees a stop request.
SPIN_BATCH_S = 0.02


def spin_batch(executor: Any, period_s: float = SPIN_BATCH_S, never: Any = None) -> None:
    """Run the executor's callbacks for ``period_s`` of wall time in one call.

    ``spin_once`` runs one callback and returns: per message one call into the executor, its
    set-up and tear-down and a ``context.ok()`` round trip to Python. Here the executor runs
    every event that comes within ``period_s`` (``spin_until_future_complete`` on a future
    that never completes), in the same order. A SIGINT/SIGTERM handler that sets a flag is
    seen by the caller within ``period_s`` (the handler does not complete a future: it may
    run while the main thread holds that future's lock).
    """
    if never is None:
        from rclpy.task import Future

        never = Future()
    executor.spin_until_future_complete(never, timeout_sec=period_s)


def spin_until_signalled(prog: str, summary_name: str, make_node: Callable[[], Any],
                         startup_errors: tuple[type[BaseException], ...], argv: Sequence[str] | None = None) -> int:
    """Init rclpy, build the node, spin it on an EventsExecutor until SIGINT/SIGTERM.

    ``make_node`` raising one of ``startup_errors`` prints one line and returns 2. On a
    clean stop the node's ``summary()`` is printed as ``"<summary_name> summary {json}"`` and
    written to ``node.cfg.summary_file`` when set. Returns the exit code.
    """
    import thor_msgs_py.env  # noqa: F401  (DDS stays on this machine)
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    args = list(sys.argv if argv is None else [prog, *argv])
    stop = {"flag": False}

    def _stop(_signum: int, _frame: Any) -> None:
        stop["flag"] = True

    if not schedule_or_say_why(prog):
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    node = None
    try:
        try:
            node = make_node()
            freeze_startup_objects()
            usage = ProcessUsage()  # imports and start-up excluded
        except startup_errors as exc:
            print(f"{prog}: {exc}", file=sys.stderr)
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        from rclpy.task import Future

        never = Future()
        while not stop["flag"]:
            spin_batch(executor, SPIN_BATCH_S, never)
        summary = {**node.summary(), **usage.figures()}
        print(f"{summary_name} summary " + json.dumps(summary), flush=True)
        if node.cfg.summary_file:
            with open(node.cfg.summary_file, "w", encoding="utf-8") as f:
                json.dump(summary, f, indent=1)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
