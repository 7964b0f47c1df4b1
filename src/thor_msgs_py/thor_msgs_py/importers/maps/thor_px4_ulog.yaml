# THOR flown with PX4 on a PixRacer (the paper's set-up), imported from its ULog (.ulg).
# Topic and field names are PX4's uORB messages as pyulog flattens them (q[0], xyz[2],
# output[3]). Where PX4 offers two topics for one value, the first one the log has is used.
# ASSUMED (check against the airframe): the board is mounted with its x axis along the
# starboard wing and z down the spin axis (PX4 FRD body = our x, -y, -z); outputs 0-5 drive
# motor_port, motor_starboard, flap_port, flap_starboard, wing_port, wing_starboard.
format: ulog
vehicle: THOR-Spartan
description: >-
  THOR on PX4 (PixRacer): external-vision or mocap odometry (else the EKF's local position
  and attitude) as the pose, the on-board attitude, gyro and accelerometer, actuator
  outputs, battery and navigation state.
actuators: [motor_port, motor_starboard, flap_port, flap_starboard, wing_port, wing_starboard]
# Channels a PX4 log may lack, depending on its logging profile: reported as missing.
optional: [attitude, onboard_attitude, gyro, accel, battery, mode]
frames:
  world: NED   # PX4's local frame: x north, y east, z down
  body: FRD    # our x (starboard wing) = board +x, our y = board -y, our z (up) = board -z
channels:
  position:
    x: [{stream: vehicle_mocap_odometry, field: "position[0]", unit: m},
        {stream: vehicle_visual_odometry, field: "position[0]", unit: m},
        {stream: vehicle_local_position, field: x, unit: m}]
    y: [{stream: vehicle_mocap_odometry, field: "position[1]", unit: m},
        {stream: vehicle_visual_odometry, field: "position[1]", unit: m},
        {stream: vehicle_local_position, field: y, unit: m}]
    z: [{stream: vehicle_mocap_odometry, field: "position[2]", unit: m},
        {stream: vehicle_visual_odometry, field: "position[2]", unit: m},
        {stream: vehicle_local_position, field: z, unit: m}]
  attitude:   # q: (w, x, y, z), FRD body -> NED
    w: [{stream: vehicle_mocap_odometry, field: "q[0]"}, {stream: vehicle_visual_odometry, field: "q[0]"},
        {stream: vehicle_attitude, field: "q[0]"}]
    x: [{stream: vehicle_mocap_odometry, field: "q[1]"}, {stream: vehicle_visual_odometry, field: "q[1]"},
        {stream: vehicle_attitude, field: "q[1]"}]
    y: [{stream: vehicle_mocap_odometry, field: "q[2]"}, {stream: vehicle_visual_odometry, field: "q[2]"},
        {stream: vehicle_attitude, field: "q[2]"}]
    z: [{stream: vehicle_mocap_odometry, field: "q[3]"}, {stream: vehicle_visual_odometry, field: "q[3]"},
        {stream: vehicle_attitude, field: "q[3]"}]
  onboard_attitude:   # the EKF's estimate, as /thor/imu orientation
    w: {stream: vehicle_attitude, field: "q[0]"}
    x: {stream: vehicle_attitude, field: "q[1]"}
    y: {stream: vehicle_attitude, field: "q[2]"}
    z: {stream: vehicle_attitude, field: "q[3]"}
  gyro:   # rad/s, FRD body
    x: [{stream: vehicle_angular_velocity, field: "xyz[0]", unit: rad/s},
        {stream: sensor_combined, field: "gyro_rad[0]", unit: rad/s}]
    y: [{stream: vehicle_angular_velocity, field: "xyz[1]", unit: rad/s},
        {stream: sensor_combined, field: "gyro_rad[1]", unit: rad/s}]
    z: [{stream: vehicle_angular_velocity, field: "xyz[2]", unit: rad/s},
        {stream: sensor_combined, field: "gyro_rad[2]", unit: rad/s}]
  accel:  # specific force, m/s2, FRD body
    x: {stream: sensor_combined, field: "accelerometer_m_s2[0]", unit: m/s2}
    y: {stream: sensor_combined, field: "accelerometer_m_s2[1]", unit: m/s2}
    z: {stream: sensor_combined, field: "accelerometer_m_s2[2]", unit: m/s2}
  command:
    # PWM outputs (actuator_outputs, µs). Motors: 1000..2000 -> throttle 0..1 (x 0.001 - 1).
    # Flaps: 1000..2000 -> -pi/8..+pi/8 rad about 1500 (x (pi/8)/500 - 1500 (pi/8)/500).
    # Wings: 1000..2000 -> collective 0..pi/2 rad (x (pi/2)/1000 - pi/2). Linear servo maps,
    # ASSUMED: replace by the airframe's calibration. A log with the normalised
    # actuator_motors / actuator_servos (PX4 >= 1.14) is read from those when it has no
    # actuator_outputs: motors 0..1 as they are, servos -1..1 times the same ranges.
    motor_port: [{stream: actuator_outputs, field: "output[0]", scale: 0.001, offset: -1.0},
                 {stream: actuator_motors, field: "control[0]"}]
    motor_starboard: [{stream: actuator_outputs, field: "output[1]", scale: 0.001, offset: -1.0},
                      {stream: actuator_motors, field: "control[1]"}]
    flap_port: [{stream: actuator_outputs, field: "output[2]", scale: 7.853981633974483e-4, offset: -1.1780972450961724},
                {stream: actuator_servos, field: "control[0]", scale: 0.39269908169872414}]
    flap_starboard: [{stream: actuator_outputs, field: "output[3]", scale: 7.853981633974483e-4, offset: -1.1780972450961724},
                     {stream: actuator_servos, field: "control[1]", scale: 0.39269908169872414}]
    wing_port: [{stream: actuator_outputs, field: "output[4]", scale: 1.5707963267948966e-3, offset: -1.5707963267948966},
                {stream: actuator_servos, field: "control[2]", scale: 0.7853981633974483, offset: 0.7853981633974483}]
    wing_starboard: [{stream: actuator_outputs, field: "output[5]", scale: 1.5707963267948966e-3, offset: -1.5707963267948966},
                     {stream: actuator_servos, field: "control[3]", scale: 0.7853981633974483, offset: 0.7853981633974483}]
  battery:
    voltage: {stream: battery_status, field: voltage_v, unit: V}
    # PX4 counts discharge current positive; sensor_msgs/BatteryState negative: sign -1.
    current: {stream: battery_status, field: current_a, unit: A, sign: -1}
    percentage: {stream: battery_status, field: remaining}
  mode:
    field: {stream: vehicle_status, field: nav_state}
    values: {"0": MANUAL, "1": ALTCTL, "2": POSCTL, "3": AUTO_MISSION, "4": AUTO_LOITER,
             "5": AUTO_RTL, "10": ACRO, "12": DESCEND, "13": TERMINATION, "14": OFFBOARD,
             "15": STAB, "17": AUTO_TAKEOFF, "18": AUTO_LAND, "19": AUTO_FOLLOW_TARGET,
             "20": AUTO_PRECLAND, "21": ORBIT}
free_flight:
  # Motor on: either motor above 10 % throttle; off the ground: 0.15 m above the first
  # position (PX4's local z origin is where the EKF started, normally on the ground).
  command_above: {motor_port: 0.1}
  z_above_m: 0.15
  bridge_s: 0.3
  min_span_s: 1.0
