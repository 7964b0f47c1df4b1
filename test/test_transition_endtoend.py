"""The sequencer and the FT-b table flying the full THOR-Mini dynamics (compiled simulator).

The hover and FT-a controllers belong to thor_control (being written), so the run starts
where FT-a leaves the craft: upright, not rotating, wings at the cruise angle, hovering on
its motors at 20 m. A test stand-in (``ft_standin_controller``) follows the sequencer's
setpoints; the sequencer sees only the simulated (noisy) mocap pose and gyro.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ft_standin_controller import TailsitterRateFollower
from thor_dynamics.model import initial_state
from thor_dynamics.scenarios import SensorSnapshot
from thor_dynamics.sensors import SensorSuite
from thor_dynamics.simulator import Simulator
from thor_transition.attitude import angle_between, cruise_attitude, upright_from_paper_heading
from thor_transition.authority import rate_bounds
from thor_transition.sequencer import FtFlightController, FtPhase, FtSequencer, SequencerConfig
from thor_transition.tables import FtTable, default_table_path


class UprightHold:
    """HOVER/FT_A stand-in: the craft is already at rest with its wings at the cruise angle."""

    def __init__(self, follower: TailsitterRateFollower, q_hold: np.ndarray, wing: float) -> None:
        self.f, self.q, self.wing = follower, q_hold, wing

    def update(self, t, sensors, sp, dt_s):
        return self.f.update(t, sensors, dataclasses.replace(sp, attitude_wxyz=self.q, body_rate_rad_s=None,
                                                             wing_angle_rad=self.wing), dt_s)


@pytest.mark.parametrize("heading, target", [(0.4, math.pi / 2), (-1.6, math.pi / 2)])
def test_sequencer_flies_ft_b_to_cruise_in_the_simulator(mini, heading, target):
    table = FtTable.load(default_table_path("mini"), mini)
    th = mini.actuators.cruise_wing_angle_rad
    x0 = initial_state(mini, position=(0.0, 0.0, 20.0), yaw_rad=-heading)  # ENU yaw -heading: heading of body y
    x0[13:15] = th
    sim = Simulator(mini, x0=x0)
    sensors = SensorSuite(mini, np.random.default_rng(7), noise=True)
    follower = TailsitterRateFollower(mini, lambda: sim.x.copy(), rate_bounds(mini).trim_throttle)
    hold = UprightHold(follower, upright_from_paper_heading(heading), th)
    seq = FtSequencer(mini, table, SequencerConfig(target_heading_rad=target))
    fc = FtFlightController(seq, {FtPhase.HOVER: hold, FtPhase.FT_A: hold, FtPhase.FT_B: follower,
                                  FtPhase.CRUISE: follower, FtPhase.ABORT: follower})
    fc.request_transition()
    dt, n = 0.004, 4
    sf = np.array([0.0, 0.0, mini.environment.gravity_m_s2])
    errors, modes = [], []
    while sim.t < 9.0 and not (fc.mode == "CRUISE" and sim.t - seq.status.phase_since_s > 0.3):
        stamp = sim.stamp_ns
        snap = SensorSnapshot(imu=sensors.imu(stamp, sim.x, sf), pose=sensors.mocap(stamp, sim.x))
        cmd = fc.update(sim.t, snap, dt)
        if fc.mode == "FT_B" and seq.status.t_f_s is not None:
            tau = sim.t - seq.status.phase_since_s
            if tau <= seq.status.t_f_s:
                errors.append(angle_between(sim.x[6:10], seq._reference(tau)))
        modes.append(fc.mode)
        _, sfs = sim.step(cmd, n)
        sf = sfs[-1]
    seen = [m for i, m in enumerate(modes) if i == 0 or modes[i - 1] != m]
    print(f"heading {heading:+.2f} target {target:.2f}: yaw_init {seq.status.yaw_init_rad:+.3f} t_f {seq.status.t_f_s:.3f} s, "
          f"max error to reference {math.degrees(max(errors)):.2f} deg, end error to q_f "
          f"{math.degrees(angle_between(sim.x[6:10], cruise_attitude(target))):.2f} deg, height {sim.x[2]:.2f} m, "
          f"speed {np.linalg.norm(sim.x[3:6]):.1f} m/s")
    assert seen == ["HOVER", "FT_A", "FT_B", "CRUISE"], seen
    assert math.degrees(max(errors)) < 8.0  # true attitude stays on the FT-b reference
    assert math.degrees(angle_between(sim.x[6:10], cruise_attitude(target))) < 8.0
    assert sim.x[2] > 20.0 - SequencerConfig().max_altitude_loss_m
    # flying forward along the target heading (paper heading -> ENU direction)
    v = sim.x[3:6]
    along = v[0] * math.sin(target) + v[1] * math.cos(target)
    assert along > 2.0
