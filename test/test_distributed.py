"""The distributed layer (thor_dynamics.distributed): same results as serial, resume, retries, clean-up.

Every cluster here is a 2-worker local Dask cluster on tiny tasks; every test checks that
no worker process is left when it ends.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

import tasks_for_tests as tt
from thor_dynamics.distributed import RunError, dask_client, run_tasks


def _workers_alive() -> list[psutil.Process]:
    """Worker processes (multiprocessing spawn children) below this process."""
    out = []
    for c in psutil.Process().children(recursive=True):
        try:
            if "spawn_main" in " ".join(c.cmdline()):
                out.append(c)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.fixture(autouse=True)
def no_workers_left():
    assert not _workers_alive()
    yield
    deadline = time.monotonic() + 10.0
    while _workers_alive() and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _workers_alive()
    for c in left:  # clean up for the next test, but fail this one
        c.kill()
    assert not left, f"worker processes left behind: {[c.pid for c in left]}"


def _tasks(n, **extra):
    return [{"key": f"t{i:02d}", "seed": 100 + i, **extra} for i in range(n)]


def test_two_workers_give_the_serial_results(tmp_path):
    tasks = _tasks(8, sleep_s=0.05)
    serial = run_tasks(tt.seeded, tasks, tmp_path / "serial", workers=0, progress=False)
    dist = run_tasks(tt.seeded, tasks, tmp_path / "dist", workers=2, progress=False)
    assert list(dist.results) == [t["key"] for t in tasks]  # task order, whatever the finishing order
    assert dist.results == serial.results
    assert dist.results["t03"]["tuple"] == [1, 2]  # through JSON in both
    workers = {json.loads((tmp_path / "dist" / "results" / f"{t['key']}.json").read_text())["worker"] for t in tasks}
    assert len(workers) == 2  # both workers flew some
    m = json.loads((tmp_path / "dist" / "manifest.json").read_text())
    assert m["function"] == "tasks_for_tests:seeded"
    assert m["done"] == [t["key"] for t in tasks] and m["failed"] == {}
    assert m["tasks"] == tasks and m["runs"][-1]["status"] == "complete" and m["runs"][-1]["ran"] == 8
    assert m["code"]["git"] is None or len(m["code"]["git"]) == 40


def test_local_cluster_listens_on_127_0_0_1_only():
    with dask_client(workers=2) as client:
        pids = [os.getpid(), *client.run(os.getpid).values()]
        assert len(pids) == 3
        listening = []
        for pid in {*pids, *(c.pid for c in psutil.Process().children(recursive=True))}:
            try:
                conns = psutil.Process(pid).net_connections(kind="inet")
            except psutil.NoSuchProcess:
                continue
            listening += [c.laddr for c in conns if c.status == psutil.CONN_LISTEN]
        assert len(listening) >= 3  # the scheduler, each worker (and the nannies)
        assert {a.ip for a in listening} == {"127.0.0.1"}, listening


class _Stop(Exception):
    pass


def test_a_stopped_run_resumes_where_it_stopped(tmp_path):
    tasks = _tasks(8, sleep_s=0.1)
    reference = run_tasks(tt.seeded, tasks, tmp_path / "ref", workers=0, progress=False).results
    seen = []

    def stop_after_three(key, result):
        seen.append(key)
        if len(seen) == 3:
            raise _Stop()

    with pytest.raises(_Stop):
        run_tasks(tt.seeded, tasks, tmp_path / "run", workers=2, progress=False, on_result=stop_after_three)
    m = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert m["runs"][-1]["status"].startswith("stopped: _Stop")
    first = {p.stem for p in (tmp_path / "run" / "results").glob("*.json")}
    assert set(seen) <= first and 3 <= len(first) < 8 and set(m["done"]) == first
    again = run_tasks(tt.seeded, tasks, tmp_path / "run", workers=2, progress=False)
    assert set(again.skipped) == first
    assert set(again.ran) == {t["key"] for t in tasks} - first
    assert again.results == reference
    m = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert [r["status"] for r in m["runs"]][-1] == "complete" and len(m["runs"]) == 2
    # a finished run asked again runs nothing
    assert run_tasks(tt.seeded, tasks, tmp_path / "run", workers=0, progress=False).ran == []


def test_a_killed_worker_loses_nothing(tmp_path):
    """Kill (SIGKILL) the worker that is half-way through a task: the task runs again elsewhere."""
    from distributed import Client, LocalCluster

    log = tmp_path / "starts.txt"
    tasks = [{"key": f"t{i:02d}", "seed": i, "sleep_s": 0.2 if i == 0 else 1.0, "log": str(log)} for i in range(6)]
    out = tmp_path / "run"
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cluster, \
            Client(cluster) as client:
        pids = set(client.run(os.getpid).values())

        def kill_the_other(key, result):
            if not killed:  # t00 is done; the other worker is in the middle of t01
                done_by = int(json.loads((out / "results" / f"{key}.json").read_text())["worker"].rsplit(":", 1)[1])
                victim = (pids - {done_by}).pop()
                os.kill(victim, signal.SIGKILL)
                killed.append(victim)

        run = run_tasks(tt.seeded, tasks, out, scheduler=cluster.scheduler_address, progress=False,
                        on_result=kill_the_other)
    assert killed and not psutil.pid_exists(killed[0]) or psutil.Process(killed[0]).status() == psutil.STATUS_ZOMBIE
    assert run.failed == {} and len(run.results) == 6
    reference = {t["key"]: tt.seeded({**t, "log": None, "sleep_s": 0}) for t in tasks}
    assert run.results == json.loads(json.dumps(reference))
    starts = [line.split() for line in log.read_text().splitlines()]
    on_victim = {k for k, pid in starts if int(pid) == killed[0]}
    final = {t["key"]: json.loads((out / "results" / f"{t['key']}.json").read_text())["worker"] for t in tasks}
    retried = [k for k in on_victim if not final[k].endswith(f":{killed[0]}")]
    assert retried, (starts, final)  # a task the victim had started was finished by another worker


def test_failures_are_recorded_and_run_again(tmp_path):
    tasks = _tasks(4)
    run = run_tasks(tt.fails_for_odd_seeds, tasks, tmp_path, workers=0, progress=False)
    assert sorted(run.failed) == ["t01", "t03"] and sorted(run.results) == ["t00", "t02"]
    assert "RuntimeError: odd seed 101" in run.failed["t01"]
    rec = json.loads((tmp_path / "results" / "t01.json").read_text())
    assert rec["result"] is None and "odd seed 101" in rec["error"]
    m = json.loads((tmp_path / "manifest.json").read_text())
    assert m["failed"] == {"t01": "RuntimeError: odd seed 101", "t03": "RuntimeError: odd seed 103"}
    again = run_tasks(tt.fails_for_odd_seeds, tasks, tmp_path, workers=0, progress=False)
    assert sorted(again.ran) == ["t01", "t03"] and sorted(again.skipped) == ["t00", "t02"]
    bad = run_tasks(tt.not_json, _tasks(1), tmp_path / "nj", workers=0, progress=False)
    assert "not plain JSON" in bad.failed["t00"]


def test_a_folder_of_another_run_is_refused(tmp_path):
    tasks = _tasks(2)
    run_tasks(tt.seeded, tasks, tmp_path, workers=0, progress=False, params={"n": 2})
    with pytest.raises(RunError, match="other parameters .*n"):
        run_tasks(tt.seeded, tasks, tmp_path, workers=0, progress=False, params={"n": 3})
    with pytest.raises(RunError, match="holds a run of tasks_for_tests:seeded"):
        run_tasks(tt.fails_for_odd_seeds, tasks, tmp_path, workers=0, progress=False, params={"n": 2})
    changed = [{**tasks[0], "seed": 7}, tasks[1]]
    with pytest.raises(RunError, match="t00.json: was computed for another task"):
        run_tasks(tt.seeded, changed, tmp_path, workers=0, progress=False, params={"n": 2})
    before = (tmp_path / "results" / "t00.json").read_text()
    assert json.loads(before)["task"]["seed"] == 100  # nothing overwritten
    for bad, word in (([{"seed": 1}], "with a 'key'"), ([{"key": "a/b"}], "a file name"),
                      ([{"key": "a"}, {"key": "a"}], "appears twice"), ([{"key": "a", "x": object()}], "not plain JSON")):
        with pytest.raises(RunError, match=word):
            run_tasks(tt.seeded, bad, tmp_path / "x", workers=0, progress=False)
    with pytest.raises(RunError, match="top-level function"):
        run_tasks(lambda t: t, tasks, tmp_path / "y", workers=0, progress=False)
    with pytest.raises(RunError, match="not both"):
        run_tasks(tt.seeded, tasks, tmp_path / "z", workers=2, scheduler="tcp://127.0.0.1:1", progress=False)


def test_two_processes_building_the_same_model_build_it_once(tmp_path):
    code = (
        "import sys, time, numpy as np\n"
        "from thor_dynamics import compiled\n"
        "from thor_dynamics.params import load_vehicle\n"
        "from thor_dynamics.model import initial_state\n"
        "p = load_vehicle('spartan')\n"
        "while time.time() < float(sys.argv[1]): time.sleep(0.005)\n"
        "cm = compiled.compiled_model(p)\n"
        "xs, sf, rc = cm.rollout(initial_state(p, omega_z_rad_s=20.0), np.full(6, 0.3), 1e-3, 200)\n"
        "print(compiled.BUILD_COUNT, repr(float(xs.sum())), rc)\n"
    )
    env = {**os.environ, "THOR_CACHE_DIR": str(tmp_path / "cache")}
    start = time.time() + 3.0  # both past their imports, then both ask at once
    procs = [subprocess.Popen([sys.executable, "-c", code, str(start)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    lines = [o[0].split() for o in outs]
    assert sorted(int(line[0]) for line in lines) == [0, 1]  # one built, the other waited and loaded it
    assert lines[0][1:] == lines[1][1:] and lines[0][2] == "0"
    files = sorted(f.name for f in (tmp_path / "cache").iterdir())
    assert len([f for f in files if f.endswith(".so")]) == 1 and not [f for f in files if f.endswith(".part")], files
