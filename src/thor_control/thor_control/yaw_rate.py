"""Yaw-rate lock, Eq. (22): the PI of :mod:`thor_dynamics.omega_lock`, re-exported.

The law lives in ``thor_dynamics`` (the scenarios of the paper's Sec. 2.4 test flights run
it without this package); the hover stack imports it from here.
"""
from thor_dynamics.omega_lock import YawRateGains, YawRatePI, YawRateStatus

__all__ = ["YawRateGains", "YawRatePI", "YawRateStatus"]
