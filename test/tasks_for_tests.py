"""Tiny tasks for the distributed-engine tests (importable by the workers as ``tasks_for_tests``)."""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np


def seeded(task):
    """Draws of the task's seed (the same on any worker); optional sleep; a start line per attempt."""
    if task.get("log"):
        with open(task["log"], "a") as f:
            f.write(f"{task['key']} {os.getpid()}\n")
    time.sleep(task.get("sleep_s", 0.0))
    rng = np.random.default_rng(task["seed"])
    x = rng.normal(size=4)
    return {"x": [float(v) for v in x], "norm": float(np.linalg.norm(x)), "seed": task["seed"], "tuple": (1, 2)}


def fails_for_odd_seeds(task):
    if task["seed"] % 2:
        raise RuntimeError(f"odd seed {task['seed']}")
    return {"seed": task["seed"]}


def not_json(task):
    return {"path": Path("/tmp")}
