"""Controller factories for the node and graph tests (``controllers_for_tests:NAME``)."""
from __future__ import annotations

import numpy as np

from thor_dynamics.scenarios import SCENARIOS, OmegaLockController


class _SwitchesToAbort(OmegaLockController):
    """The omega lock, then ABORT (motors off) from t = 1 s: a mode sequence to check."""

    def update(self, t, sensors, dt_s):
        u = super().update(t, sensors, dt_s)
        if t >= 1.0:
            self.mode = "ABORT"
            u = np.array(u, dtype=float)
            u[:2] = 0.0
        return u


def hover_then_abort(p, opts, x0):
    return _SwitchesToAbort(p, SCENARIOS["hover"].schedule)


def not_a_controller(p, opts, x0):
    return 42


class _TransitionOnRequest(OmegaLockController):
    """The omega lock; FT_A from the first update after request_transition()."""

    def __init__(self, p, schedule):
        super().__init__(p, schedule)
        self._requested = False

    def request_transition(self):
        self._requested = True
        return True

    def update(self, t, sensors, dt_s):
        if self._requested:
            self.mode = "FT_A"
        return super().update(t, sensors, dt_s)


def transition_on_request(p, opts, x0):
    return _TransitionOnRequest(p, SCENARIOS["hover"].schedule)


def slow_to_start(p, opts, x0):
    """The hover omega lock after 3 s of start-up (imports, a table to load...)."""
    import time

    time.sleep(3.0)
    return OmegaLockController(p, SCENARIOS["hover"].schedule)
