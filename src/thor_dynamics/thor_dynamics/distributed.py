"""Many independent tasks on Dask distributed: results to a folder as they come, resumable.

:func:`run_tasks` is the whole interface::

    from thor_dynamics.distributed import run_tasks

    def fly(task):                  # a top-level function: the workers import it by name
        ...                         # task: a dict of plain JSON values with a "key"
        return {"max_tilt": 0.1}    # plain JSON values

    run = run_tasks(fly, [{"key": f"s{s:03d}", "seed": s} for s in range(64)], "/tmp/out")
    run.results["s007"]             # what fly returned for that task

* **Where it runs.** By default a local Dask cluster of one single-threaded worker process
  per core, listening on 127.0.0.1 only (no dashboard), started for the call and shut down
  when it returns or raises (Ctrl-C and SIGTERM included). ``workers=N`` sets the number
  of processes; ``workers=0`` runs the tasks one after the other in this process (no
  engine; for debugging and as the serial reference). ``scheduler="tcp://HOST:PORT"`` uses
  an existing cluster (SLURM, Kubernetes: docs/scale.md); its workers need the project
  installed, and the functions must be importable there.
* **What it writes.** ``OUT/results/KEY.json`` for each task as it finishes (the task, what
  ``fn`` returned or the error, the worker, the wall time, the code version), written to a
  temporary name and renamed, so a file is whole or absent; ``OUT/manifest.json``: the
  function, the caller's ``params``, the task list, the code version (git commit, dirty
  flag, package versions), which keys are done and failed, and one record per call
  (refreshed every few seconds and at the end; the result files are what counts).
* **Resume.** A call on a folder that holds a manifest of the same function and ``params``
  runs only the tasks with no successful result there (failed ones run again); a folder of
  another function or other ``params``, or a stored result of a different task under the
  same key, is refused with a :class:`RunError`, so nothing recorded is overwritten by
  mistake. ``resume=False`` runs every task again and replaces each file as its new result
  comes.
* **Retries.** A task whose worker dies (killed, out of memory) is given by the scheduler
  to another worker; the nanny restarts the dead one. After ``allowed-failures`` deaths
  (Dask's ``distributed.scheduler.allowed-failures``, 3) the task is recorded as failed
  (``KilledWorker``) and the run goes on. A task whose ``fn`` raises is not retried (the
  same task raises again): it is recorded as failed with the traceback.
* **Same seeds, same results.** The engine only moves tasks and results: a task's result
  depends on its dict alone, so a run on N workers, a resumed run and a serial run give the
  same results (values round-trip through JSON in every case, so they compare equal).
* **Progress.** A tqdm bar on stderr with the caller's running ``summary(results)`` after
  it; ``on_result(key, result)`` may return a line to print (stdout) as each task ends.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import logging
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

MANIFEST = "manifest.json"
RESULTS_DIR = "results"
FORMAT = "thor-run/1"
#: Keys: file names on every system.
KEY_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+,-]{0,199}$")
#: The manifest's ``done`` list is refreshed at most this often, s (a 10,000-task manifest is ~1 MB).
MANIFEST_INTERVAL_S = 5.0


class RunError(ValueError):
    """Bad tasks or arguments, or an output folder that holds another run (the message names it)."""


@dataclass
class RunResult:
    """What :func:`run_tasks` found and did.

    Attributes
    ----------
    out_dir : the output folder.
    results : key -> what ``fn`` returned (through JSON), in task order, for every task with
        a successful result: run now or found in the folder.
    failed : key -> error text (traceback, or the engine's error) for the tasks that failed now.
    ran : keys run by this call (successful or not), in the order they finished.
    skipped : keys found done in the folder and not run again.
    wall_s : wall time of the call, s.
    """

    out_dir: Path
    results: dict[str, Any]
    failed: dict[str, str] = field(default_factory=dict)
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    wall_s: float = 0.0


# ------------------------------------------------------------------ what runs on a worker


def call_task(fn: Callable[[dict[str, Any]], Any], task: dict[str, Any]) -> dict[str, Any]:
    """Run ``fn(task)`` on a worker; an exception becomes an error record (never raised to the engine)."""
    t0 = time.perf_counter()
    record: dict[str, Any] = {"worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        record["result"] = fn(task)
        record["error"] = None
    except Exception:  # noqa: BLE001 - the task failed; the run goes on and records why
        record["result"] = None
        record["error"] = traceback.format_exc(limit=20)
    record["wall_s"] = time.perf_counter() - t0
    return record


# ------------------------------------------------------------------ the folder


def function_name(fn: Callable[..., Any]) -> str:
    """``module:qualname`` of a top-level function; RunError for a lambda or a nested function."""
    qual = getattr(fn, "__qualname__", "")
    mod = getattr(fn, "__module__", None)
    if not callable(fn) or not qual or "<" in qual or mod is None:
        raise RunError(f"fn must be a top-level function (importable as module:name), got {fn!r}")
    return f"{mod}:{qual}"


def code_version(fn: Callable[..., Any] | None = None) -> dict[str, Any]:
    """Git commit and dirty flag of the checkout that holds ``fn`` (or this file), and package versions."""
    from importlib import metadata

    mod = sys.modules.get(getattr(fn, "__module__", "") or "")
    where = Path(getattr(mod, "__file__", None) or __file__).resolve().parent
    out: dict[str, Any] = {"git": None, "dirty": None, "packages": {}}
    try:
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if head.returncode == 0:
            out["git"] = head.stdout.strip()
            st = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
            out["dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    for name in ("thor_dynamics", "thor_control", "thor_transition", "thor_msgs_py", "dask", "distributed", "numpy",
                 "casadi"):
        try:
            out["packages"][name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _plain(obj: Any, what: str) -> Any:
    """``obj`` through JSON (tuples become lists); RunError naming ``what`` if it is not JSON."""
    try:
        return json.loads(json.dumps(obj))
    except (TypeError, ValueError) as exc:
        raise RunError(f"{what} is not plain JSON: {exc}") from None


def _write_json(path: Path, obj: Any) -> None:
    """Whole or absent: a temporary file beside ``path``, then an atomic rename."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    os.replace(tmp, path)


def _check_tasks(tasks: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    out = []
    seen: set[str] = set()
    for i, t in enumerate(tasks):
        if not isinstance(t, Mapping) or "key" not in t:
            raise RunError(f"task {i} must be a mapping with a 'key', got {t!r:.80}")
        key = t["key"]
        if not isinstance(key, str) or not KEY_RE.match(key):
            raise RunError(f"task {i}: key {key!r} must be 1-200 of A-Z a-z 0-9 _ . = + , - (a file name)")
        if key in seen:
            raise RunError(f"task {i}: key {key!r} appears twice")
        seen.add(key)
        out.append(_plain(dict(t), f"task {key!r}"))
    return out


class _Folder:
    """The output folder: manifest, result files, and the resume rules of the module docstring."""

    def __init__(self, out_dir: str | Path, fname: str, params: Any, tasks: list[dict[str, Any]], resume: bool) -> None:
        self.root = Path(out_dir)
        if self.root.exists() and not self.root.is_dir():
            raise RunError(f"{self.root}: exists and is not a folder")
        self.results_dir = self.root / RESULTS_DIR
        self.path = self.root / MANIFEST
        self.tasks = tasks
        self.by_key = {t["key"]: t for t in tasks}
        self.manifest: dict[str, Any] = {}
        if self.path.exists():
            try:
                old = json.loads(self.path.read_text())
            except (OSError, ValueError) as exc:
                raise RunError(f"{self.path}: unreadable manifest ({exc}); use another folder") from None
            if old.get("function") != fname:
                raise RunError(f"{self.root}: holds a run of {old.get('function')}, not {fname}; use another folder")
            if old.get("params") != params:
                diff = sorted(k for k in set(old.get("params") or {}) | set(params or {})
                              if (old.get("params") or {}).get(k) != (params or {}).get(k)) \
                    if isinstance(old.get("params"), dict) and isinstance(params, dict) else ["params"]
                raise RunError(f"{self.root}: holds a run with other parameters ({', '.join(diff)}); "
                               "resume with the same arguments or use another folder")
            self.manifest = old
        self.done: dict[str, Any] = {}
        if self.results_dir.is_dir():
            for f in sorted(self.results_dir.glob("*.json")):
                key = f.stem
                if key not in self.by_key:
                    continue  # a result of a task not asked for now: left as it is
                try:
                    rec = json.loads(f.read_text())
                except (OSError, ValueError):
                    continue  # cannot happen with the atomic writes; run the task again
                if rec.get("task") != self.by_key[key]:
                    raise RunError(f"{f}: was computed for another task than {key!r} asks for now; "
                                   "use another folder")
                if rec.get("error") is None and resume:
                    self.done[key] = rec.get("result")
        self.failed: dict[str, str] = {}

    def start(self, fname: str, params: Any, code: dict[str, Any], engine: dict[str, Any]) -> None:
        self.results_dir.mkdir(parents=True, exist_ok=True)
        m = self.manifest
        m.setdefault("format", FORMAT)
        m["function"] = fname
        m["params"] = params
        m.setdefault("created", _now())
        m["code"] = code
        m["tasks"] = self.tasks
        m.setdefault("runs", []).append({"started": _now(), "finished": None, "status": "running", "code": code,
                                         "engine": engine, "found_done": len(self.done), "ran": 0})
        self.flush()

    def record(self, key: str, rec: dict[str, Any], code: dict[str, Any]) -> None:
        rec = {"key": key, "task": self.by_key[key], **rec, "finished": _now(), "code_git": code.get("git")}
        _write_json(self.results_dir / f"{key}.json", rec)
        if rec["error"] is None:
            self.done[key] = rec["result"]
            self.failed.pop(key, None)
        else:
            self.failed[key] = rec["error"]
        self.manifest["runs"][-1]["ran"] += 1

    def flush(self, status: str | None = None) -> None:
        m = self.manifest
        m["updated"] = _now()
        m["done"] = [t["key"] for t in self.tasks if t["key"] in self.done]
        m["failed"] = {k: (v.strip().splitlines() or [""])[-1] for k, v in self.failed.items()}
        if status is not None:
            m["runs"][-1]["status"] = status
            m["runs"][-1]["finished"] = _now()
        _write_json(self.path, m)


# ------------------------------------------------------------------ the engine


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: on ``scheduler``, or on a local cluster started (and closed) here.

    The local cluster: ``workers`` (default: one per core) processes of one thread each, under
    nannies that restart a dead one, scheduler and workers on 127.0.0.1, no dashboard.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise RunError(f"--scheduler {scheduler!r}: cannot connect ({type(exc).__name__}: {exc})") from None
        with client:
            yield client
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      worker_dashboard_address=None, silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.wait_for_workers(n, timeout=120)
        yield client


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """In the main thread, SIGTERM raises KeyboardInterrupt, so the cluster is shut down and the manifest written."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGTERM) != signal.SIG_DFL:
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def run_tasks(fn: Callable[[dict[str, Any]], Any], tasks: Sequence[Mapping[str, Any]], out_dir: str | Path, *,
              scheduler: str | None = None, workers: int | None = None, resume: bool = True, progress: bool = True,
              params: Any = None, summary: Callable[[dict[str, Any]], str] | None = None,
              on_result: Callable[[str, Any], str | None] | None = None) -> RunResult:
    """Run ``fn(task)`` for every task, writing each result to ``out_dir`` as it comes (module docstring).

    Parameters
    ----------
    fn : top-level function of one task dict, returning plain JSON values.
    tasks : mappings of plain JSON values, each with a unique ``key`` (a file name; stable
        across runs: a resumed run matches results by key).
    out_dir : output folder (created).
    scheduler : address of an existing Dask scheduler (``tcp://HOST:PORT``); None: a local cluster.
    workers : local worker processes (default: one per core; 0: serially in this process).
        Only without ``scheduler``.
    resume : skip the tasks done in ``out_dir`` (False: run them all again).
    progress : a progress bar on stderr.
    params : what the run is beyond its tasks (plain JSON), kept in the manifest; a resume
        must give the same.
    summary : ``summary(results)`` -> a short text after the bar (results: key -> result so far).
    on_result : ``on_result(key, result)`` after each successful task; a returned string is printed.

    Returns
    -------
    RunResult. Raises RunError for bad arguments; an exception of ``summary`` or
    ``on_result``, or KeyboardInterrupt, stops the run (the cluster is shut down, what is
    done stays in ``out_dir``) and propagates.
    """
    t_start = time.perf_counter()
    fname = function_name(fn)
    if scheduler is not None and workers is not None:
        raise RunError("give workers (a local cluster) or scheduler (an existing one), not both")
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise RunError(f"workers must be an integer >= 0, got {workers!r}")
    task_list = _check_tasks(tasks)
    params = _plain(params, "params")
    folder = _Folder(out_dir, fname, params, task_list, resume)
    skipped = [t["key"] for t in task_list if t["key"] in folder.done]
    todo = [t for t in task_list if t["key"] not in folder.done]
    code = code_version(fn)
    engine = {"scheduler": scheduler, "workers": (os.cpu_count() or 1) if workers is None and scheduler is None
              else workers}
    folder.start(fname, params, code, engine)
    run = RunResult(folder.root, {}, ran=[], skipped=skipped)
    bar = _Bar(len(task_list), len(skipped), progress, summary, folder)
    status = "stopped"
    try:
        with _sigterm_as_interrupt():
            if todo:
                if workers == 0:
                    records: Iterator[tuple[str, dict[str, Any]]] = ((t["key"], call_task(fn, t)) for t in todo)
                    _consume(records, fn, folder, code, run, bar, on_result)
                else:
                    with dask_client(scheduler, workers) as client:
                        futures, by_dask_key = _submit(client, fn, todo)
                        try:
                            _consume(_dask_records(futures, by_dask_key), fn, folder, code, run, bar, on_result)
                        finally:  # stopped early: nothing of this run stays queued on the cluster
                            client.cancel([f for f in futures if not f.done()])
        status = "complete" if not run.failed else f"complete, {len(run.failed)} failed"
    except BaseException as exc:
        status = f"stopped: {type(exc).__name__}: {exc}"
        raise
    finally:
        bar.close()
        folder.flush(status)
        run.results = {t["key"]: folder.done[t["key"]] for t in task_list if t["key"] in folder.done}
        run.failed = dict(folder.failed)
        run.wall_s = time.perf_counter() - t_start
    return run


def _submit(client: Any, fn: Callable[..., Any], todo: list[dict[str, Any]]) -> tuple[list[Any], dict[str, str]]:
    """Every task to the scheduler at once (in task order: Dask runs the earlier ones first)."""
    token = uuid.uuid4().hex[:8]  # several runs, or clients, may share a scheduler
    dask_keys = [f"thor-task-{token}-{t['key']}" for t in todo]
    futures = client.map(call_task, [fn] * len(todo), todo, key=dask_keys, pure=False)
    return futures, {dk: t["key"] for dk, t in zip(dask_keys, todo)}


def _dask_records(futures: list[Any], by_dask_key: dict[str, str]) -> Iterator[tuple[str, dict[str, Any]]]:
    """(key, record) as the futures finish."""
    from distributed import as_completed

    for fut in as_completed(futures):
        try:
            rec = fut.result()
        except Exception as exc:  # noqa: BLE001 - KilledWorker and the like: the task failed
            rec = {"worker": None, "result": None, "error": f"{type(exc).__name__}: {exc}", "wall_s": None}
        fut.release()
        yield by_dask_key[fut.key], rec


def _consume(records: Iterator[tuple[str, dict[str, Any]]], fn: Callable[..., Any], folder: _Folder,
             code: dict[str, Any], run: RunResult, bar: "_Bar", on_result: Callable[[str, Any], str | None] | None) -> None:
    for key, rec in records:
        if rec["error"] is None:
            try:
                rec["result"] = json.loads(json.dumps(rec["result"]))
            except (TypeError, ValueError) as exc:
                rec = {**rec, "result": None, "error": f"RunError: {function_name(fn)} returned a value that is "
                                                       f"not plain JSON for {key!r}: {exc}"}
        folder.record(key, rec, code)
        run.ran.append(key)
        line = None
        if rec["error"] is None and on_result is not None:
            line = on_result(key, rec["result"])
        bar.update(key, rec, line)


class _Bar:
    """tqdm on stderr (when asked), the running summary, lines from on_result, and the manifest's refresh."""

    def __init__(self, total: int, initial: int, show: bool, summary: Callable[[dict[str, Any]], str] | None,
                 folder: _Folder) -> None:
        self.summary = summary
        self.folder = folder
        self.last_flush = time.monotonic()
        self.last_summary = 0.0
        self.tqdm = None
        if show:
            from tqdm import tqdm

            tty = sys.stderr.isatty()
            self.tqdm = tqdm(total=total, initial=initial, unit="task", file=sys.stderr, dynamic_ncols=tty,
                             mininterval=0.5 if tty else 30.0, smoothing=0.1)

    def update(self, key: str, rec: dict[str, Any], line: str | None) -> None:
        now = time.monotonic()
        if line is not None:
            if self.tqdm is not None:
                self.tqdm.write(line, file=sys.stdout)
            else:
                print(line, flush=True)
        if rec["error"] is not None:
            msg = f"task {key} failed: {(rec['error'].strip().splitlines() or [''])[-1]}"
            if self.tqdm is not None:
                self.tqdm.write(msg, file=sys.stderr)
            else:
                print(msg, file=sys.stderr, flush=True)
        if self.tqdm is not None:
            if self.summary is not None and now - self.last_summary >= 1.0:
                self.tqdm.set_postfix_str(self.summary(self.folder.done), refresh=False)
                self.last_summary = now
            self.tqdm.update(1)
        if now - self.last_flush >= MANIFEST_INTERVAL_S:
            self.folder.flush()
            self.last_flush = now

    def close(self) -> None:
        if self.tqdm is not None:
            if self.summary is not None and self.folder.done:
                self.tqdm.set_postfix_str(self.summary(self.folder.done), refresh=False)
            self.tqdm.close()


# ------------------------------------------------------------------ CLI helpers


def add_engine_arguments(ap: argparse.ArgumentParser) -> None:
    """``--scheduler``, ``--workers``, ``--no-resume``, ``--no-progress`` (for :func:`engine_options`)."""
    g = ap.add_argument_group("engine (Dask distributed, docs/scale.md)")
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="an existing Dask scheduler (default: a local cluster, one worker per core)")
    g.add_argument("--workers", default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core; 0: serially in this process)")
    g.add_argument("--no-resume", action="store_true", help="run every task again, even those done in --out")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")


def engine_options(a: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`run_tasks` from :func:`add_engine_arguments`; RunError naming a bad one."""
    workers = None
    if a.workers is not None:
        try:
            workers = int(a.workers)
        except ValueError:
            raise RunError(f"--workers must be an integer >= 0, got {a.workers!r}") from None
        if workers < 0:
            raise RunError(f"--workers must be an integer >= 0, got {a.workers!r}")
    if a.scheduler is not None:
        if workers is not None:
            raise RunError("give --workers (a local cluster) or --scheduler (an existing one), not both")
        if not re.match(r"^(tcp|tls|ucx|ws|wss)://[^\s/]+:\d+$", a.scheduler):
            raise RunError(f"--scheduler {a.scheduler!r}: expected tcp://HOST:PORT")
    return {"scheduler": a.scheduler, "workers": workers, "resume": not a.no_resume, "progress": not a.no_progress}
