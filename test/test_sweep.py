"""thor-sweep on the distributed engine: the same figures as serial flights, resume, one-line errors."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from dataclasses import asdict

import pytest

from thor_dynamics import sweep


def test_seed_and_grid_parsing(spartan):
    assert sweep.parse_seeds("0-3,8,2") == [0, 1, 2, 3, 8]
    for bad in ("3-1", "a", "-2", ""):
        with pytest.raises(sweep.SweepError, match="--seeds"):
            sweep.parse_seeds(bad)
    grid = sweep.parse_grid(["hover_aero.k_wl=0.0016,0.0017", "motor.rotor_inertia_kg_m2=1e-6,2e-6,3e-6"], spartan)
    assert len(grid) == 6 and grid[0] == {"hover_aero.k_wl": 0.0016, "motor.rotor_inertia_kg_m2": 1e-6}
    assert sweep.parse_grid([], spartan) == [{}]
    for bad, word in ((["hover_aero.k_xx=1"], "not a parameter"), (["nope.k_wl=1"], "not a parameter group"),
                      (["hover_aero.k_wl"], "group.key=v1"), (["hover_aero.k_wl=a"], "numbers"),
                      (["hover_aero.k_wl=1", "hover_aero.k_wl=2"], "twice"), (["name=1"], "not a parameter group")):
        with pytest.raises(sweep.SweepError, match=word):
            sweep.parse_grid(bad, spartan)
    p = sweep.with_overrides(spartan, {"hover_aero.k_wl": 0.0018})
    assert p.hover_aero.k_wl == 0.0018 and p.digest() != spartan.digest()
    with pytest.raises(sweep.SweepError, match="rigid_body.mass_kg"):
        sweep.with_overrides(spartan, {"rigid_body.mass_kg": -1.0})


def test_sweep_cli_on_two_workers_matches_serial_flights_and_resumes(tmp_path):
    out = tmp_path / "sweep"
    args = [sys.executable, "-m", "thor_dynamics.sweep", "--vehicle", "spartan", "--scenario", "hover_box", "--seeds", "0-1",
            "--grid", "hover_aero.k_wl=0.0016,0.0017", "--duration", "1", "--workers", "2", "--no-progress",
            "--out", str(out)]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "4 flown now, 0 done before, 0 failed" in r.stdout
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [row["key"] for row in rows] == ["g000-s0000", "g000-s0001", "g001-s0000", "g001-s0001"]
    assert {row["hover_aero.k_wl"] for row in rows} == {"0.0016", "0.0017"}
    assert sorted(f.name for f in (out / "recordings").iterdir()) == [f"{row['key']}.mcap" for row in rows]
    md = (out / "summary.md").read_text()
    assert "| 0.0016 | 2 | 0 |" in md and "| 0.0017 | 2 | 0 |" in md
    # the same tasks flown here, one after the other: the same figures
    manifest = json.loads((out / "manifest.json").read_text())
    for task in manifest["tasks"][:2]:
        mine = sweep.fly({**task, "recording": None})
        stored = json.loads((out / "results" / f"{task['key']}.json").read_text())["result"]
        mine.pop("flight_wall_s"), stored.pop("flight_wall_s")
        assert json.loads(json.dumps(mine)) == stored
        assert stored["max_tilt_rad"] > 0 and stored["alt_max_m"] >= stored["alt_min_m"]
        assert stored["messages"]["/thor/imu"] > 0 and stored["messages_total"] == sum(stored["messages"].values())
    # the same command again flies nothing; other parameters on the same folder are refused
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "0 flown now, 4 done before" in r.stdout, r.stderr
    r = subprocess.run([*args[:-2], "--seeds", "0-2", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "other parameters (seeds)" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args, word", [
    (["--scenario", "nope"], "--scenario"), (["--scenario", "hover", "--seeds", "x"], "--seeds"),
    (["--scenario", "hover", "--grid", "hover_aero.k_xx=1"], "k_xx"), (["--scenario", "hover", "--workers", "-1"], "--workers"),
    (["--scenario", "hover", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
    (["--scenario", "hover", "--scheduler", "localhost"], "--scheduler"), (["--scenario", "hover", "--duration", "0"], "--duration"),
    (["--scenario", "hover", "--vehicle", "nope"], "--vehicle")])
def test_sweep_cli_bad_input_is_one_line(tmp_path, capsys, args, word):
    assert sweep.main([*args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0] and err[0].startswith("error:"), err
