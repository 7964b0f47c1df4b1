"""The cores never import rclpy (STYLE.md: a pure core, thin ROS nodes)."""
from __future__ import annotations

import subprocess
import sys

CORES = ["thor_dynamics.model", "thor_dynamics.simulator", "thor_dynamics.scenarios", "thor_dynamics.symbolic",
         "thor_dynamics.compiled", "thor_dynamics.sensors", "thor_dynamics.distributed", "thor_dynamics.sweep",
         "thor_control.yaw_rate", "thor_msgs_py.recording",
         "thor_msgs_py.samples", "thor_msgs_py.cdr", "thor_transition"]


def test_cores_import_with_rclpy_unimportable():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError('rclpy is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"for m in {CORES!r}:\n"
        "    __import__(m)\n"
        "assert not any(k == 'rclpy' or k.startswith('rclpy.') for k in sys.modules)\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
