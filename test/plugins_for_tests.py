"""Extra-physics plug-ins used by the tests (importable as ``plugins_for_tests:NAME``)."""
from __future__ import annotations

import math


def constant_lift(t, state, command):
    """0.5 N up along body z."""
    return (0.0, 0.0, 0.5), (0.0, 0.0, 0.0)


def raises_after_one_second(t, state, command):
    if t >= 1.0:
        raise RuntimeError("sensor fell off")
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def nan_after_one_second(t, state, command):
    return (0.0, 0.0, math.nan if t >= 1.0 else 0.0), (0.0, 0.0, 0.0)


def tries_to_write_state(t, state, command):
    state.position[0] = 5.0
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def wrong_shape(t, state, command):
    return (0.0, 0.0), (0.0, 0.0, 0.0)


not_callable = 3


def downdraft_from_6_8_s(t, state, command):
    """A 4 N downdraft (world -z) from t = 6.8 s to 8.0 s, returned in the body frame."""
    if not 6.8 <= t < 8.0:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    w, x, y, z = (float(c) for c in state.quaternion)
    # third row of R(q) (body -> world) is the world z axis seen from the body: R^T e_z
    down = -4.0
    return ((2 * (x * z - w * y)) * down, (2 * (y * z + w * x)) * down, (1 - 2 * (x * x + y * y)) * down), \
        (0.0, 0.0, 0.0)


def takes_5_ms(t, state, command):
    """A slow model: 5 ms of wall time a call (5x the 1 ms physics step)."""
    import time

    time.sleep(0.005)
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def huge_force(t, state, command):
    """A force no vehicle survives: 1e200 N along body x."""
    return (1e200, 0.0, 0.0), (0.0, 0.0, 0.0)


def system_exit_at_half_a_second(t, state, command):
    if t >= 0.5:
        raise SystemExit(0)
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def keyboard_interrupt_at_half_a_second(t, state, command):
    if t >= 0.5:
        raise KeyboardInterrupt
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


class _Odd(BaseException):
    pass


def base_exception_at_half_a_second(t, state, command):
    if t >= 0.5:
        raise _Odd("not an Exception")
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
