"""The scenario registry: thor_dynamics never imports thor_control (issue 14, item 5).

thor_control registers its closed-loop scenarios through the ``thor.scenarios`` entry point
(its setup.py); thor_dynamics.scenarios.all_scenarios() finds them without an import upwards.
"""
from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DYNAMICS = ROOT / "src" / "thor_dynamics" / "thor_dynamics"


def _imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    out: set[str] = set()
    for node in ast.walk(tree):  # every import, at module level or inside a function
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_no_module_of_thor_dynamics_names_an_import_of_the_packages_above_it():
    files = sorted(DYNAMICS.rglob("*.py"))
    assert len(files) > 10
    bad = {str(f.relative_to(DYNAMICS)): sorted(m for m in _imports_of(f)
                                                if m.split(".")[0] in ("thor_control", "thor_transition"))
           for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


_BLOCKED = r"""
import importlib, pkgutil, sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == 'thor_control' or name.startswith('thor_control.'):
            raise ImportError('thor_control is blocked in this test')
sys.meta_path.insert(0, Block())
import thor_dynamics
failed = []
for m in pkgutil.walk_packages(thor_dynamics.__path__, 'thor_dynamics.'):
    try:
        importlib.import_module(m.name)
    except Exception as exc:
        failed.append(f'{m.name}: {exc}')
from thor_dynamics import scenarios
known = scenarios.all_scenarios()
from thor_dynamics.sim_node import find_scenario
find_scenario('hover')
assert not any(k.split('.')[0] == 'thor_control' for k in sys.modules), 'thor_control imported'
print('failed', failed)
print('known', sorted(known))
print('plugin_errors', len(scenarios.PLUGIN_ERRORS), scenarios.PLUGIN_ERRORS[0][:40] if scenarios.PLUGIN_ERRORS else '')
"""


def test_thor_dynamics_imports_and_lists_its_scenarios_with_thor_control_unimportable(tmp_path):
    env = {**os.environ, "ROS_LOG_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", _BLOCKED], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in proc.stdout.strip().splitlines())
    assert lines["failed"] == "[]"
    known = eval(lines["known"])  # noqa: S307 - our own printout of a list of names
    assert {"hover", "drag_test", "lift_test", "open_loop"} <= set(known)
    assert "full_flight" not in known and "hover_box" not in known
    # the entry point is declared (thor_control is installed) but cannot load: named, not raised
    assert lines["plugin_errors"].startswith("1 thor_control")


def test_thor_sim_list_shows_the_control_scenarios_through_the_entry_point():
    from importlib.metadata import entry_points

    eps = [e for e in entry_points(group="thor.scenarios") if e.name == "thor_control"]
    assert [e.value for e in eps] == ["thor_control.scenarios:CONTROL_SCENARIOS"]
    exe = Path(sys.executable).with_name("thor-sim")
    proc = subprocess.run([str(exe), "list"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    names = [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]
    assert {"hover", "hover_box", "ft_a", "full_flight", "cruise_orbit"} <= set(names)
    assert "not loaded" not in proc.stderr


def test_register_scenarios_at_run_time_and_its_checks():
    from thor_dynamics import scenarios as sc

    extra = sc.Scenario("registry_probe", "a probe", 1.0, lambda t, p: sc.Setpoints())
    try:
        sc.register_scenarios({"registry_probe": extra})
        assert sc.find_scenario("registry_probe") is extra
    finally:
        sc._REGISTERED.pop("registry_probe", None)
    with pytest.raises(ValueError, match="registry_probe"):
        sc.find_scenario("registry_probe")
    with pytest.raises(ValueError, match="must map to a Scenario of that name"):
        sc.register_scenarios({"other_name": extra})
