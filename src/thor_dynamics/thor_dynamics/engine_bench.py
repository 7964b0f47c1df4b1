"""Dask distributed against Ray on this machine: the measurement behind docs/scale.md.

The project pins Dask; to compare, install Ray beside it in a throwaway venv (docs/scale.md)
and alternate the two in one run::

    python -m thor_dynamics.engine_bench --engine dask,ray
    python -m thor_dynamics.engine_bench --engine dask     # the project's venv

Each round runs in a fresh Python process and starts a local cluster of 2 or 1
single-threaded worker processes on 127.0.0.1, the engines and worker counts alternated (so that a change of the machine's load hits all
alike), and measures:

* start-up: from nothing to every worker having answered a task (its pid), s;
* overhead per task: ``--empty`` empty tasks submitted at once (wall / tasks), the round
  trip of one empty task at a time, and ``--short`` 10 ms tasks (``time.sleep``: wall x
  workers / tasks - 10 ms);
* memory: RSS and PSS (``/proc/PID/smaps_rollup``) of each worker, idle and after the
  flights, and the PSS of every process the engine started (workers, nannies, raylet, ...);
* the per-worker start cost of a flight: importing the simulator and the controllers,
  loading (first round: building, in a fresh cache shared by the workers) the compiled
  model, and the first flight on the worker against the later ones;
* throughput of real tasks: ``--flights`` flights of ``--duration`` s of the Spartan's
  hover_box (:func:`thor_dynamics.sweep.fly`: the flight, its recording in the worker's
  temporary folder, and its measurement), against the same flights serially in this process.

Every figure is printed; nothing is asserted except that the distributed flights gave the
same figures as the serial ones.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence


# ------------------------------------------------------------------ tasks (top level: picklable)


def noop(i: int) -> int:
    return i


def sleep10(i: int) -> int:
    time.sleep(0.010)
    return i


def pid(_: int = 0) -> int:
    time.sleep(0.2)  # long enough that the w tasks of a round land on w workers
    return os.getpid()


def warm(vehicle: str) -> dict[str, Any]:
    """What a worker pays once: imports, and the compiled model (built or loaded)."""
    t0 = time.perf_counter()
    from thor_dynamics import compiled
    from thor_dynamics.model import ModelOptions
    from thor_dynamics.params import load_vehicle
    from thor_dynamics.scenarios import all_scenarios, run_scenario  # noqa: F401

    all_scenarios()  # the registry loads the control scenarios (thor_control) through its entry point
    t1 = time.perf_counter()
    builds = compiled.BUILD_COUNT
    compiled.compiled_model(load_vehicle(vehicle), ModelOptions())
    t2 = time.perf_counter()
    return {"pid": os.getpid(), "import_s": t1 - t0, "model_s": t2 - t1, "built": compiled.BUILD_COUNT - builds,
            "rss_mb": rss_pss_mb(os.getpid())[0]}


def rss_pss_mb(p: int) -> tuple[float, float]:
    """(RSS, PSS) of process ``p`` in MB (0 if it is gone)."""
    try:
        text = Path(f"/proc/{p}/smaps_rollup").read_text()
    except OSError:
        return 0.0, 0.0
    vals = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0] in ("Rss:", "Pss:"):
            vals[parts[0]] = int(parts[1]) / 1024.0
    return vals.get("Rss:", 0.0), vals.get("Pss:", 0.0)


def descendants(root: int) -> list[int]:
    """Every live process below ``root`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [root]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


# ------------------------------------------------------------------ the two engines


class DaskEngine:
    name = "dask"

    def __init__(self, workers: int) -> None:
        from .distributed import dask_client  # the local cluster run_tasks starts

        self.stack = contextlib.ExitStack()
        self.client = self.stack.enter_context(dask_client(workers=workers))

    def map(self, fn: Callable, items: Sequence[Any]) -> list[Any]:
        return self.client.gather(self.client.map(fn, list(items), pure=False))

    def one(self, fn: Callable, item: Any) -> Any:
        return self.client.submit(fn, item, pure=False).result()

    def close(self) -> None:
        self.stack.close()

    @staticmethod
    def version() -> str:
        import dask
        import distributed
        return f"dask {dask.__version__}, distributed {distributed.__version__}"


class RayEngine:
    name = "ray"

    def __init__(self, workers: int) -> None:
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # no usage report leaves the machine
        import ray

        self.ray = ray
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 _node_ip_address="127.0.0.1", object_store_memory=200 * 1024 ** 2, logging_level=logging.ERROR)
        self._remote: dict[Callable, Any] = {}

    def _r(self, fn: Callable) -> Any:
        if fn not in self._remote:
            self._remote[fn] = self.ray.remote(num_cpus=1)(fn)
        return self._remote[fn]

    def map(self, fn: Callable, items: Sequence[Any]) -> list[Any]:
        rf = self._r(fn)
        return self.ray.get([rf.remote(x) for x in items])

    def one(self, fn: Callable, item: Any) -> Any:
        return self.ray.get(self._r(fn).remote(item))

    def close(self) -> None:
        self.ray.shutdown()

    @staticmethod
    def version() -> str:
        import ray
        return f"ray {ray.__version__}"


ENGINES: dict[str, Any] = {"dask": DaskEngine, "ray": RayEngine}


# ------------------------------------------------------------------ one round


def flight_tasks(n: int, duration_s: float, first_seed: int = 0) -> list[dict[str, Any]]:
    from .sweep import make_tasks

    return make_tasks("spartan", "hover_box", list(range(first_seed, first_seed + n)), [{}], duration_s, None)


def comparable(r: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in r.items() if k != "flight_wall_s"}


def one_round(engine_cls: Any, workers: int, a: argparse.Namespace) -> dict[str, Any]:
    # the tasks by their module's name (under ``python -m`` this file is also ``__main__``)
    from thor_dynamics.engine_bench import noop, pid, sleep10, warm
    from thor_dynamics.sweep import fly

    me = os.getpid()
    base_rss = rss_pss_mb(me)[0]
    t0 = time.perf_counter()
    eng = engine_cls(workers)
    pids = set(eng.map(pid, range(workers)))
    startup = time.perf_counter() - t0 - 0.2  # less the pid task's own sleep
    r: dict[str, Any] = {"workers": workers, "startup_s": startup, "distinct_pids": len(pids)}
    try:
        r["idle_worker_rss_mb"] = statistics.mean(rss_pss_mb(p)[0] for p in pids)
        r["idle_worker_pss_mb"] = statistics.mean(rss_pss_mb(p)[1] for p in pids)
        r["engine_pss_mb"] = sum(rss_pss_mb(p)[1] for p in descendants(me))
        r["engine_procs"] = len(descendants(me))
        r["driver_rss_growth_mb"] = rss_pss_mb(me)[0] - base_rss
        eng.map(noop, range(20))  # warm the path
        t = time.perf_counter()
        eng.map(noop, range(a.empty))
        r["empty_ms"] = 1e3 * (time.perf_counter() - t) / a.empty
        t = time.perf_counter()
        for i in range(a.roundtrips):
            eng.one(noop, i)
        r["roundtrip_ms"] = 1e3 * (time.perf_counter() - t) / a.roundtrips
        t = time.perf_counter()
        eng.map(sleep10, range(a.short))
        r["short_overhead_ms"] = 1e3 * ((time.perf_counter() - t) * workers / a.short - 0.010)
        w = eng.map(warm, ["spartan"] * workers)
        # one flight per worker first: what is left of a worker's start cost (controller tables, caches)
        first = eng.map(fly, flight_tasks(workers, a.duration, first_seed=10_000))
        for ww, ff in zip(w, first):
            ww["first_flight_s"] = ff["flight_wall_s"]
        r["warm"] = w
        tasks = flight_tasks(a.flights, a.duration)
        t = time.perf_counter()
        res = eng.map(fly, tasks)
        r["flights_wall_s"] = time.perf_counter() - t
        r["flight_median_s"] = statistics.median(x["flight_wall_s"] for x in res)
        r["flights"] = [comparable(x) for x in res]
        r["busy_worker_rss_mb"] = statistics.mean(rss_pss_mb(p)[0] for p in pids)
        r["busy_worker_pss_mb"] = statistics.mean(rss_pss_mb(p)[1] for p in pids)
    finally:
        t = time.perf_counter()
        eng.close()
        r["shutdown_s"] = time.perf_counter() - t
    time.sleep(1.0)
    left = descendants(me)
    r["left_behind"] = len(left)
    r["left_names"] = sorted({_cmdline(p) for p in left})
    return r


def _cmdline(p: int) -> str:
    try:
        return Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()[:120]
    except OSError:
        return "?"


def _round_in_subprocess(engine: str, workers: int, argv: Sequence[str]) -> dict[str, Any]:
    """One round in a fresh Python process (an engine's state never leaks into the next round)."""
    cmd = [sys.executable, "-m", "thor_dynamics.engine_bench", *argv, "--one-round", f"{engine}:{workers}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    lines = [line for line in proc.stdout.splitlines() if line.startswith(_JSON_MARK)]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"round {engine}:{workers} failed (rc {proc.returncode}): {proc.stderr[-2000:]}")
    return json.loads(lines[-1][len(_JSON_MARK):])


_JSON_MARK = "ROUND-JSON "


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_dynamics.engine_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--engine", default="dask", help="dask, ray, or dask,ray (alternated round by round in one run)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds per engine and worker count (alternated)")
    ap.add_argument("--empty", type=int, default=500, help="empty tasks per round")
    ap.add_argument("--roundtrips", type=int, default=50, help="one-at-a-time empty tasks per round")
    ap.add_argument("--short", type=int, default=200, help="10 ms tasks per round")
    ap.add_argument("--flights", type=int, default=24, help="hover_box flights per round")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of each flight")
    ap.add_argument("--one-round", default=None, help=argparse.SUPPRESS)  # ENGINE:WORKERS, run by main itself
    a = ap.parse_args(argv)
    if a.one_round is not None:
        e, _, w = a.one_round.partition(":")
        print(_JSON_MARK + json.dumps(one_round(ENGINES[e], int(w), a)), flush=True)
        return 0
    if min(a.rounds, a.empty, a.roundtrips, a.short, a.flights) < 1 or not a.duration > 0:
        print("error: --rounds, --empty, --roundtrips, --short, --flights must be >= 1 and --duration > 0",
              file=sys.stderr)
        return 2
    names = [e.strip() for e in a.engine.split(",") if e.strip()]
    if not names or any(e not in ENGINES for e in names) or len(set(names)) != len(names):
        print(f"error: --engine {a.engine!r}: expected dask, ray or dask,ray", file=sys.stderr)
        return 2
    versions = []
    for e in names:
        try:
            versions.append(ENGINES[e].version())
        except ImportError as exc:
            print(f"error: --engine {e}: not installed in this venv ({exc})", file=sys.stderr)
            return 2
    cache = tempfile.mkdtemp(prefix="thor_engine_bench_cache_")
    os.environ["THOR_CACHE_DIR"] = cache  # inherited by the rounds and their workers: the first round builds it
    print(f"# {'; '.join(versions)}; Python {sys.version.split()[0]}; {os.cpu_count()} cores; "
          f"{a.flights} x {a.duration:g} s hover_box flights a round; compiled-model cache {cache} (fresh)")
    from .sweep import fly

    rounds = []
    for k in range(a.rounds):
        for workers in (2, 1):  # the first round: two workers race to build the model
            for e in (names if k % 2 == 0 else names[::-1]):
                r = _round_in_subprocess(e, workers, argv if argv is not None else sys.argv[1:])
                r["engine"] = e
                rounds.append(r)
    warm("spartan")
    serial_s = math.inf
    for _ in range(a.rounds):
        t = time.perf_counter()
        serial = [comparable(fly(t_)) for t_ in flight_tasks(a.flights, a.duration)]
        serial_s = min(serial_s, time.perf_counter() - t)
    for r in rounds:
        r["identical_to_serial"] = r["flights"] == serial
    print("\n| round | engine | workers | start-up s | empty task ms (batch) | round trip ms | 10 ms task overhead ms | "
          "worker RSS / PSS idle MB | worker RSS / PSS after flights MB | engine PSS MB (procs) | flights s | "
          "flights/min | same as serial | shutdown s |")
    print("|" + "---|" * 14)
    for i, r in enumerate(rounds):
        print(f"| {i} | {r['engine']} | {r['workers']} | {r['startup_s']:.2f} | {r['empty_ms']:.2f} | "
              f"{r['roundtrip_ms']:.2f} | {r['short_overhead_ms']:.2f} | "
              f"{r['idle_worker_rss_mb']:.0f} / {r['idle_worker_pss_mb']:.0f} | "
              f"{r['busy_worker_rss_mb']:.0f} / {r['busy_worker_pss_mb']:.0f} | {r['engine_pss_mb']:.0f} "
              f"({r['engine_procs']}) | {r['flights_wall_s']:.1f} | {60 * a.flights / r['flights_wall_s']:.1f} | "
              f"{'yes' if r['identical_to_serial'] else 'NO'} | {r['shutdown_s']:.2f} |")
    print(f"\nserial in this process (best of {a.rounds}): {serial_s:.1f} s = {60 * a.flights / serial_s:.1f} flights/min")
    print("\n| engine | workers | start-up s | empty task ms | round trip ms | 10 ms task overhead ms | engine PSS MB | "
          "flights/min | vs serial |")
    print("|" + "---|" * 9)
    med = statistics.median
    for e in names:
        for workers in (1, 2):
            rs = [r for r in rounds if r["engine"] == e and r["workers"] == workers]
            fl = med(r["flights_wall_s"] for r in rs)
            print(f"| {e} | {workers} | {med(r['startup_s'] for r in rs):.2f} | {med(r['empty_ms'] for r in rs):.2f} | "
                  f"{med(r['roundtrip_ms'] for r in rs):.2f} | {med(r['short_overhead_ms'] for r in rs):.2f} | "
                  f"{med(r['engine_pss_mb'] for r in rs):.0f} | {60 * a.flights / fl:.1f} | {serial_s / fl:.2f}x |")
    print("(medians over the rounds)")
    print("serial flights: the same figures as every distributed round: "
          + ("yes" if all(r["identical_to_serial"] for r in rounds) else "NO"))
    print("\nper-worker start cost (imports, then the compiled model: built = 1 where this worker built it):")
    for i, r in enumerate(rounds):
        for w in r["warm"]:
            print(f"  round {i} ({r['engine']}, {r['workers']} w) pid {w['pid']}: imports {w['import_s']:.2f} s, "
                  f"model {w['model_s']:.2f} s, built {w['built']}; its first flight {w['first_flight_s']:.2f} s "
                  f"(later flights: median {r['flight_median_s']:.2f} s)")
    left = sorted({n for r in rounds for n in r["left_names"]})
    if left:
        print("processes alive after a round's shutdown (children of this process): " + "; ".join(left))
    return 0


if __name__ == "__main__":
    sys.exit(main())
