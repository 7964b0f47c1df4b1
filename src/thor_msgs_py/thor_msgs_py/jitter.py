"""How late a realtime loop runs, and how late this machine lets any thread run.

:class:`LagMeter` counts a realtime loop's late steps and its stalls, :class:`SlowParts`
keeps the longest runs of its parts (the simulator's realtime mode uses both). :func:`platform_stalls` measures the machine itself: one thread,
nothing else of the project running, that sleeps to a deadline every millisecond and does
a simulator step's worth of work, in ``SCHED_FIFO`` where the process may (else fair
scheduled), with what the kernel says the thread did during each stall. A stall of a lone
real-time thread that was not waiting for a CPU is the platform's (a virtual CPU the host
took away, a timer interrupt that came late), and no setting of a node removes it from a
flight either.

Run: ``python -m thor_msgs_py.jitter --seconds 40`` (one line of figures, then the stalls).
"""
from __future__ import annotations

import argparse
import heapq
import sys
import time
from typing import Any

from thor_msgs_py.cli_args import positive, rt_priority
from thor_msgs_py.env import REALTIME_PRIORITY, leave_realtime_priority, request_realtime_priority


class LagMeter:
    """How far the realtime steps start behind their wall-clock deadlines.

    The deadline of step ``i`` is ``t0 + i * dt`` (absolute: a late step does not move the
    ones after it, so lateness never accumulates into drift; the loop catches up). A step
    that starts more than ``limit_s`` (one control tick) after its deadline is late. One
    stall makes a run of late steps (the steps caught up back to back after it, each still
    behind): ``late_steps`` counts the steps, ``late_episodes`` the runs, the stalls.
    ``stalls`` keeps the first :attr:`KEEP` of them: the sim time its first late step was due
    (``at_s``, when given) and its largest lag, so that a stall can be put beside what the
    flight was doing then (a phase change, a recorder's chunk).
    """

    KEEP = 20

    def __init__(self, limit_s: float) -> None:
        self.limit_s = limit_s
        self.late_steps = 0
        self.late_episodes = 0
        self.max_lag_s = 0.0
        self.stalls: list[dict[str, float | None]] = []
        self._late = False

    def observe(self, lag_s: float, at_s: float | None = None) -> bool:
        """Record that a step (due at sim time ``at_s``) starts ``lag_s`` after its deadline
        (>= 0); whether it is late."""
        self.max_lag_s = max(self.max_lag_s, lag_s)
        late = lag_s > self.limit_s
        if late:
            self.late_steps += 1
            if not self._late:
                self.late_episodes += 1
                if len(self.stalls) < self.KEEP:
                    self.stalls.append({"at_s": None if at_s is None else round(at_s, 4), "max_lag_ms": 0.0})
            if self.stalls and self.late_episodes <= self.KEEP:
                st = self.stalls[-1]
                st["max_lag_ms"] = round(max(float(st["max_lag_ms"] or 0.0), lag_s * 1e3), 3)
        self._late = late
        return late


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


class SlowParts:
    """The longest runs of the named parts of a loop (a realtime step's wait, its hand-over of
    messages, its physics and publishing), to say where a stall was spent.

    ``add`` keeps a part only when it took more than ``floor_s``, and only the ``keep`` longest
    (a heap: a few comparisons a call, nothing stored for the ordinary steps)."""

    def __init__(self, floor_s: float = 0.001, keep: int = 40) -> None:
        self.floor_s, self.keep = floor_s, keep
        self._heap: list[tuple[float, float, str]] = []

    def add(self, part: str, seconds: float, at_s: float) -> None:
        """``part`` took ``seconds`` at sim time ``at_s``."""
        if seconds <= self.floor_s:
            return
        item = (seconds, at_s, part)
        if len(self._heap) < self.keep:
            heapq.heappush(self._heap, item)
        elif item > self._heap[0]:
            heapq.heapreplace(self._heap, item)

    def top(self, n: int = 10) -> list[dict[str, float | str]]:
        """The ``n`` longest, longest first: ``{"part", "ms", "at_s"}``."""
        return [{"part": part, "ms": round(1e3 * sec, 3), "at_s": round(at, 4)}
                for sec, at, part in sorted(self._heap, reverse=True)[:n]]


def thread_schedstat() -> tuple[int, int] | None:
    """The calling thread's time on a CPU and time runnable but waiting for one, ns
    (``/proc/thread-self/schedstat``), None where unreadable."""
    try:
        with open("/proc/thread-self/schedstat", encoding="ascii") as f:
            ran, waited = f.read().split()[:2]
        return int(ran), int(waited)
    except (OSError, ValueError):
        return None


def platform_stalls(seconds: float, step_s: float = 0.001, work_s: float = 0.0003, limit_s: float = 0.004,
                    realtime_priority: int = REALTIME_PRIORITY) -> dict[str, Any]:
    """A lone thread that sleeps to the deadline ``t0 + i * step_s`` and then works ``work_s``,
    for ``seconds``: its late steps (over ``limit_s``), its stalls and its policy.

    Per stall (the first :attr:`LagMeter.KEEP`): the wall time from the step before to the
    late one, and what the kernel says the thread did meanwhile (``/proc/thread-self/schedstat``,
    which advances at the scheduler's ticks): ``ran_ms`` on a CPU, ``waited_ms`` runnable
    waiting for one. A gap that is neither waiting nor work (a sleep that ended late, or "ran"
    without getting on) is time the guest did not have: the host's. It runs in this thread, in
    ``SCHED_FIFO`` at ``realtime_priority`` for the run where the process may
    (:func:`thor_msgs_py.env.request_realtime_priority`), back after.
    """
    prio = request_realtime_priority(realtime_priority)
    meter = LagMeter(limit_s)
    details: list[dict[str, float | None]] = []
    waited_total = 0.0
    try:
        t0 = time.monotonic()
        prev_t, prev = t0, thread_schedstat()
        n = int(round(seconds / step_s))
        for i in range(1, n + 1):
            target = t0 + i * step_s
            now = time.monotonic()
            if now < target:
                time.sleep(target - now)
                now = time.monotonic()
            cur = thread_schedstat()
            ran_ns, waited_ns = (None, None) if cur is None or prev is None else (cur[0] - prev[0], cur[1] - prev[1])
            episodes = meter.late_episodes
            meter.observe(max(now - target, 0.0), i * step_s)
            waited_total += (waited_ns or 0) * 1e-9
            if meter.late_episodes != episodes and len(details) < LagMeter.KEEP:
                details.append({"gap_ms": round(1e3 * (now - prev_t), 2),
                                "ran_ms": None if ran_ns is None else round(ran_ns * 1e-6, 2),
                                "waited_ms": None if waited_ns is None else round(waited_ns * 1e-6, 2)})
            prev_t, prev = now, cur
            _busy(work_s)
    finally:
        if prio is not None:
            leave_realtime_priority()
    return {"seconds": seconds, "policy": "fair" if prio is None else f"SCHED_FIFO {prio}",
            "late_steps": meter.late_steps, "stalls": meter.late_episodes, "max_lag_ms": meter.max_lag_s * 1e3,
            "waited_ms": 1e3 * waited_total,
            "first_stalls": [{**st, **d} for st, d in zip(meter.stalls, details)]}


def stalls_line(fig: dict[str, Any]) -> str:
    """:func:`platform_stalls` as one line."""
    return (f"{fig['seconds']:g} s, {fig['policy']}: late steps {fig['late_steps']} in {fig['stalls']} stalls "
            f"(max lag {fig['max_lag_ms']:.1f} ms); runnable waiting for a CPU {fig['waited_ms']:.1f} ms in all")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m thor_msgs_py.jitter", description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=positive, default=40.0, help="how long the thread runs, s")
    p.add_argument("--realtime-priority", type=rt_priority, default=REALTIME_PRIORITY, metavar="0..99",
                   help="SCHED_FIFO priority where the process may set one (0: fair scheduled)")
    args = p.parse_args(argv)
    fig = platform_stalls(args.seconds, realtime_priority=args.realtime_priority)
    print("lone 1 kHz thread (0.3 ms of work a step, late over 4 ms): " + stalls_line(fig))
    for st in fig["first_stalls"]:
        print(f"  stall at {st['at_s']:.3f} s: max lag {st['max_lag_ms']:.1f} ms; {st['gap_ms']} ms since the step "
              f"before, of which the kernel has it on a CPU {st['ran_ms']} ms, waiting for one {st['waited_ms']} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
