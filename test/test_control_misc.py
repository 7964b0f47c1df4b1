"""thor_control cores import without rclpy; the bench CLI runs headless and rejects bad input."""
from __future__ import annotations

import subprocess
import sys

MODULES = ["thor_control.azimuth", "thor_control.collective", "thor_control.cyclic", "thor_control.hover",
           "thor_control.ft_a", "thor_control.identify", "thor_control.disturbances", "thor_control.scenarios",
           "thor_control.evaluate", "thor_control.bench", "thor_control.yaw_rate", "thor_control.cruise",
           "thor_control.figures"]


def test_control_cores_import_with_rclpy_unimportable():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError('rclpy is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"for m in {MODULES!r}:\n"
        "    __import__(m)\n"
        "assert not any(k == 'rclpy' or k.startswith('rclpy.') for k in sys.modules)\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_bench_runs_and_prints_both_stacks():
    proc = subprocess.run([sys.executable, "-m", "thor_control.bench", "--updates", "40"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert lines[0].startswith("hover stack (THOR-Mini):") and "us/update" in lines[0]
    assert lines[1].startswith("FT-a stack (THOR-Mini):") and "us/update" in lines[1]


def test_bench_bad_input_is_one_line_error():
    for args, word in ((["--vehicle", "no_such_craft"], "--vehicle"), (["--updates", "0"], "--updates")):
        proc = subprocess.run([sys.executable, "-m", "thor_control.bench", *args], capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2
        err = proc.stderr.strip().splitlines()
        assert len(err) == 1 and word in err[0] and "Traceback" not in proc.stderr


def test_figures_cli_runs_headless_on_a_short_hover(tmp_path):
    png = tmp_path / "track.png"
    proc = subprocess.run([sys.executable, "-m", "thor_control.figures", "hover_box", "--duration", "2", "--gust", "0",
                           "--png", str(png)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "inside_box=True" in proc.stdout and "flown=2.0 s" in proc.stdout
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_figures_cli_bad_input_is_one_line_error(tmp_path):
    existing = tmp_path / "x.mcap"
    existing.write_bytes(b"")
    for args, word in ((["nope"], "figure"), (["hover_box", "--duration", "-1"], "--duration"),
                       (["ft_a", "--vehicle", "spartan"], "collective"), (["hover_box", "--out", str(existing)], "--out")):
        proc = subprocess.run([sys.executable, "-m", "thor_control.figures", *args], capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2, (args, proc.stderr)
        err = proc.stderr.strip().splitlines()
        assert len(err) == 1 and word in err[0] and "Traceback" not in proc.stderr
