"""FT-b lookup tables: the shipped table, interpolation edges, file checks, the CLI and the bench."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from thor_transition import bench, tables_cli
from thor_transition.authority import rate_bounds
from thor_transition.optimize import SolverSettings, solve_ftb
from thor_transition.tables import FORMAT_VERSION, FtTable, TableError, default_table_path, solved_yaws


@pytest.fixture(scope="module")
def table(mini):
    return FtTable.load(default_table_path("mini"), mini)


def _copy_table(tmp_path):
    src = default_table_path("mini")
    dst = tmp_path / "t.npz"
    shutil.copy(src, dst)
    shutil.copy(src.with_suffix(".json"), tmp_path / "t.json")
    return dst


def test_shipped_table_matches_the_vehicle_and_every_solve_converged(table, mini):
    m = table.meta
    assert m["format_version"] == FORMAT_VERSION
    assert m["vehicle_digest"] == mini.digest()
    assert m["grid"]["n_yaw_solved"] >= 33
    assert len(m["solves"]) == m["grid"]["n_yaw_solved"]
    assert all(s["status"] == "Solve_Succeeded" for s in m["solves"])
    assert all(s["terminal_error_rad"] < 1e-6 for s in m["solves"])
    assert len(table.yaw_rad) == 2 * m["grid"]["n_yaw_solved"] - 1
    assert table.yaw_rad[0] == -math.pi and table.yaw_rad[-1] == math.pi


def test_shipped_table_agrees_with_a_fresh_solve(table, mini):
    """The table is what the current code computes (not built by an older optimiser)."""
    y = solved_yaws(table.meta["grid"]["n_yaw_solved"])[7]
    settings = SolverSettings(**{k: table.meta["solver"][k] for k in dataclasses.asdict(SolverSettings())})
    sol = solve_ftb(float(y), rate_bounds(mini, share=table.meta["bounds"]["share"]), settings)
    assert table.t_f(y) == pytest.approx(sol.t_f_s, rel=1e-6)
    assert np.allclose(table.rates(sol.t_s[1:-1], np.full(len(sol.t_s) - 2, y)), sol.omega_rad_s[1:-1], atol=1e-5)


def test_interpolated_rates_reach_q_f_within_2_deg_on_a_4x_finer_grid(table):
    n_solved = table.meta["grid"]["n_yaw_solved"]
    fine = np.linspace(-math.pi, math.pi, 4 * 2 * (n_solved - 1) + 1)
    err = np.degrees(table.terminal_error_rad(fine, n_steps=300))
    assert err.shape == fine.shape
    assert np.all(np.isfinite(err))
    assert err.max() < 2.0, (err.max(), fine[err.argmax()])


def test_time_is_clamped_at_t_f_where_the_raw_interpolator_is_wrong(table):
    # between two solved columns of different lengths the hull reaches past t_f(yaw)
    j = 40
    y = 0.5 * (table.yaw_rad[j] + table.yaw_rad[j + 1])
    assert table.t_f_s[j] != table.t_f_s[j + 1]
    tf = table.t_f(y)
    end = table.rates(tf, y)
    past = tf + 0.5 * abs(table.t_f_s[j + 1] - table.t_f_s[j])
    raw = table._raw(np.array(past), np.array(y))
    assert np.all(np.isfinite(raw))  # inside the convex hull: no NaN to warn anyone
    assert np.max(np.abs(raw - end)) > 1e-3  # ... but not the end rate
    assert np.allclose(table.rates(past, y), end)
    assert np.allclose(table.rates(tf + 10.0, y), end)
    assert np.allclose(table.rates(-1.0, y), table.rates(0.0, y))
    # at t_f the table gives the optimised end rates of the neighbouring columns, blended
    expect = 0.5 * (table.omega_rad_s[j, -1] + table.omega_rad_s[j + 1, -1])
    assert np.allclose(end, expect, atol=0.02)


def test_yaw_is_wrapped_and_the_table_is_mirror_symmetric(table):
    t = np.array([0.1, 0.5, 0.9])
    for y in (0.4, 2.9, -1.3):
        assert np.allclose(table.rates(t, y + 2 * math.pi), table.rates(t, y))
        assert np.allclose(table.rates(t, y - 4 * math.pi), table.rates(t, y))
        assert table.t_f(y + 2 * math.pi) == pytest.approx(table.t_f(y))
        assert np.allclose(table.rates(t, -y), table.rates(t, y) * [1, -1, -1], atol=1e-9)


def test_missing_corrupt_foreign_and_stale_tables_are_refused(tmp_path, mini):
    with pytest.raises(TableError, match="not found"):
        FtTable.load(tmp_path / "nope.npz", mini)
    path = _copy_table(tmp_path)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(TableError, match="checksum"):
        FtTable.load(path, mini)
    path = _copy_table(tmp_path)
    (tmp_path / "t.json").write_text("{not json")
    with pytest.raises(TableError, match="not valid JSON"):
        FtTable.load(path, mini)
    path = _copy_table(tmp_path)
    meta = json.loads((tmp_path / "t.json").read_text())
    meta["format_version"] = 99
    (tmp_path / "t.json").write_text(json.dumps(meta))
    with pytest.raises(TableError, match="format version 99"):
        FtTable.load(path, mini)
    path = _copy_table(tmp_path)
    heavier = dataclasses.replace(mini, rigid_body=dataclasses.replace(mini.rigid_body, mass_kg=0.6))
    with pytest.raises(TableError, match="stale"):
        FtTable.load(path, heavier)
    FtTable.load(path, mini)  # the untouched copy loads


def test_non_finite_or_inconsistent_arrays_are_refused(table):
    w = table.omega_rad_s.copy()
    w[3, 4, 1] = np.nan
    with pytest.raises(TableError, match="non-finite"):
        FtTable(table.yaw_rad, table.t_s, w, table.q_wxyz, {})
    with pytest.raises(TableError, match="shapes"):
        FtTable(table.yaw_rad[:-1], table.t_s, table.omega_rad_s, table.q_wxyz, {})


def test_cli_check_build_plot(tmp_path, mini, capsys):
    assert tables_cli.main(["check", "--vehicle", "mini"]) == 0
    assert "ok:" in capsys.readouterr().out
    out = tmp_path / "small.npz"
    assert tables_cli.main(["build", "--vehicle", "mini", "--out", str(out), "--n-yaw", "3", "--intervals", "10"]) == 0
    cap = capsys.readouterr()
    assert "3/3" in cap.err and "wrote" in cap.out
    small = FtTable.load(out, mini)
    assert len(small.yaw_rad) == 5 and small.t_s.shape[1] == 11
    assert tables_cli.main(["check", "--vehicle", "mini", "--table", str(out)]) == 0
    capsys.readouterr()
    assert tables_cli.main(["plot", "--vehicle", "mini", "--table", str(out), "--out", str(tmp_path / "figs")]) == 0
    for name in ("ft_rates_surface.png", "ft_length.png"):
        f = tmp_path / "figs" / name
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000
    # refusals: one line, naming the input, non-zero
    capsys.readouterr()
    assert tables_cli.main(["build", "--vehicle", "spartan", "--out", str(tmp_path / "s.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --vehicle:") and "collective servo" in err and "\n" not in err
    heavy = tmp_path / "heavy.yaml"
    heavy.write_text(open(mini.source_file).read().replace("mass_kg: {value: 0.540", "mass_kg: {value: 0.600"))
    assert tables_cli.main(["check", "--vehicle", str(heavy), "--table", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "stale" in err and "\n" not in err


def test_cli_entry_point_refuses_bad_input_without_traceback(tmp_path):
    exe = os.path.join(os.path.dirname(sys.executable), "thor-ft-tables")
    proc = subprocess.run([exe, "build", "--vehicle", "mini", "--out", str(tmp_path / "x.npz"), "--n-yaw", "many"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "--n-yaw" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = subprocess.run([exe, "check", "--vehicle", "mini", "--table", str(tmp_path / "none.npz")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "not found" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_bench_prints_its_figures(capsys):
    assert bench.main(["--n-yaw", "3", "--intervals", "10"]) == 0
    out = capsys.readouterr().out
    for what in ("whole table build", "median solve time", "one point per call", "per point"):
        assert what in out


def test_preset_barycentric_transforms_equal_scipys_own(table):
    from scipy.spatial import Delaunay

    own = table.triangulation.transform
    lazy = Delaunay(table.triangulation.points).transform
    assert own.shape == lazy.shape
    assert np.allclose(own, lazy, rtol=0, atol=1e-9, equal_nan=True)
