# SAM, ultralight wing: log generation G4 (Sept 2025 trajectory logs, NMPC and DFBC) of the
# public repository Emmanuel555/Monocopter-OCP. Every field below is described in
# ../shared/data/monocopter-ocp/README.md ("Fields"); nothing here is tuned to one file.
format: mat
vehicle: SAM-ultralight
description: >-
  SAM single-wing monocopter, ultralight wing, G4 .mat logs (Data_time, Monocopter_XYZ (N,6),
  rotational_state_vector, ref_position, ref_velocity, motor_cmd, motor_actual_cmd,
  cmd_bod_acc, yawrate). Mocap position and the motor command sent; the unsigned spin rate
  as gyro z. No attitude, no IMU, no battery, no mode are logged.
actuators: [motor]
frames:
  world: ENU   # the mocap world frame of the logs: z up (the floor reads 0.01-0.03 m)
  body: FLU    # no body attitude is logged; body z is the spin axis, up in hover
time:
  field: Data_time   # host-PC clock, s since the control script started
  unit: s
channels:
  position:
    # Monocopter_XYZ[:, 0:3] is the mocap position (m); for the ultralight wing the
    # repository's later code logs it low-pass filtered (Chebyshev II, 100 Hz): which version
    # flew is uncertain (README). Columns 3:6 are a velocity estimate
    # that lags by 1.0-1.2 s (1 Hz Butterworth): deliberately NOT imported.
    x: {field: Monocopter_XYZ, index: 0, unit: m}
    y: {field: Monocopter_XYZ, index: 1, unit: m}
    z: {field: Monocopter_XYZ, index: 2, unit: m}
  gyro:
    # yawrate: |heading change| / nominal mocap period, rad/s, unsigned. Once per revolution
    # the unwrapped heading gives a spike of about 2 pi / Ts - omega (1500-1570 rad/s):
    # values above 300 rad/s are rejected. The spin direction is not logged; the tracked
    # point is off the spin axis, and its once-per-revolution wobble turns counter-clockwise
    # seen from above at the yawrate, in every G4 file of all three wings (measured:
    # python -m thor_msgs_py.importers.survey ../shared/data/monocopter-ocp --spin). With
    # body z up that is omega_z > 0: sign +1. (The README's "clockwise" for the short and
    # ultralight wings is the direction of their trajectories, not of the spin.)
    z: {field: yawrate, unit: rad/s, reject_above: 300, sign: 1}
  command:
    # motor_actual_cmd: the single motor command sent, Crazyflie 16-bit thrust units
    # (0..65535), clipped by the controller to [10, 65500]; normalised throttle = / 65535.
    motor: {field: motor_actual_cmd, scale: 1.5259021896696422e-05}
free_flight:
  # README: flight is motor command > 1000 (of 65535) together with z > 0.15 m.
  command_above: {motor: 0.015259021896696422}   # = 1000 / 65535
  z_above_m: 0.15
  # The cyclic terms (at the spin frequency, one revolution 0.1-0.22 s) pull the command
  # below 1000 for part of a revolution in flight: dips shorter than 0.3 s are kept.
  bridge_s: 0.3
  min_span_s: 0.5
timing:
  gap_factor: 10
  gap_min_s: 0.1
  jitter_factor: 2
