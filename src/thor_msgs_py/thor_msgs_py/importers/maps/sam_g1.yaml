# SAM, short wing: log generation G1 of the public repository Emmanuel555/Monocopter-OCP.
# Every field below is described in ../shared/data/monocopter-ocp/README.md ("Fields");
# nothing here is tuned to one file. Hover_Z/Day 1 (2025-06-25) altitude hops; the logs cover
# the whole session: on the floor, carried by hand, take-off, hops, landing.
format: mat
vehicle: SAM-short
description: >-
  SAM single-wing monocopter, short wing, G1 .mat logs (Data_time, Monocopter_XYZ (N,3), motor_cmd, ref_position, exptime). Mocap position
  and the motor command; no attitude, no IMU or spin rate, no battery, no mode are logged.
actuators: [motor]
frames:
  world: ENU   # the mocap world frame of the logs: z up (the floor reads 0.01-0.03 m)
  body: FLU    # no body attitude is logged; body z is the spin axis, up in hover
time:
  field: Data_time   # host-PC clock, s since the control script started
  unit: s
channels:
  position:
    # Monocopter_XYZ (N,3): the mocap position (m).
    x: {field: Monocopter_XYZ, index: 0, unit: m}
    y: {field: Monocopter_XYZ, index: 1, unit: m}
    z: {field: Monocopter_XYZ, index: 2, unit: m}
  command:
    # G1 logs only motor_cmd: the MPC collective, Crazyflie 16-bit thrust units, clipped
    # to [10, 65500]. It is computed every loop, armed or not, so it is non-zero on the
    # ground: the z rule of free_flight separates flight. Normalised throttle = / 65535.
    motor: {field: motor_cmd, scale: 1.5259021896696422e-05}
free_flight:
  # README: flight is motor command > 1000 (of 65535) together with z > 0.15 m.
  command_above: {motor: 0.015259021896696422}   # = 1000 / 65535
  z_above_m: 0.15
  # Dips of the rule shorter than 0.3 s (about one revolution) are kept, as for G3/G4.
  bridge_s: 0.3
  min_span_s: 0.5
timing:
  gap_factor: 10
  gap_min_s: 0.1
  jitter_factor: 2
