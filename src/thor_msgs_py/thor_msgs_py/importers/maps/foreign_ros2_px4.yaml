# A ROS 2 bag of another stack: PX4 over uXRCE-DDS (px4_msgs on /fmu/out/...), a VRPN mocap
# driver's geometry_msgs/PoseStamped, and the hardware's own sensor_msgs/JointState names.
# Schemas are read from the bag, so px4_msgs need not be installed. Topic names are the
# defaults of px4_ros_com and vrpn_mocap for a rigid body called "Thor": edit them for yours.
format: ros2bag
vehicle: THOR-Spartan
description: >-
  THOR flown with PX4 (uXRCE-DDS) under a VRPN mocap, recorded with ros2 bag.
actuators: [motor_port, motor_starboard, flap_port, flap_starboard, wing_port, wing_starboard]
optional: [onboard_attitude, gyro, accel, battery]
time:
  # px4_msgs carry PX4-clock µs stamps and the mocap a ROS-clock header: "log" puts every
  # topic on the bag's receive clock (one clock for all; transport delay included).
  stamp: log
frames:
  world: NED
  body: FRD
channels:
  position:   # the mocap driver publishes ENU / FLU poses
    frames: {world: ENU, body: FLU}
    x: {stream: /vrpn_client_node/Thor/pose, field: pose.position.x, unit: m}
    y: {stream: /vrpn_client_node/Thor/pose, field: pose.position.y, unit: m}
    z: {stream: /vrpn_client_node/Thor/pose, field: pose.position.z, unit: m}
  attitude:
    frames: {world: ENU, body: FLU}
    w: {stream: /vrpn_client_node/Thor/pose, field: pose.orientation.w}
    x: {stream: /vrpn_client_node/Thor/pose, field: pose.orientation.x}
    y: {stream: /vrpn_client_node/Thor/pose, field: pose.orientation.y}
    z: {stream: /vrpn_client_node/Thor/pose, field: pose.orientation.z}
  onboard_attitude:   # px4_msgs/VehicleOdometry: q (w, x, y, z), FRD -> NED
    w: {stream: /fmu/out/vehicle_odometry, field: "q[0]"}
    x: {stream: /fmu/out/vehicle_odometry, field: "q[1]"}
    y: {stream: /fmu/out/vehicle_odometry, field: "q[2]"}
    z: {stream: /fmu/out/vehicle_odometry, field: "q[3]"}
  gyro:
    x: {stream: /fmu/out/sensor_combined, field: "gyro_rad[0]", unit: rad/s}
    y: {stream: /fmu/out/sensor_combined, field: "gyro_rad[1]", unit: rad/s}
    z: {stream: /fmu/out/sensor_combined, field: "gyro_rad[2]", unit: rad/s}
  accel:
    x: {stream: /fmu/out/sensor_combined, field: "accelerometer_m_s2[0]", unit: m/s2}
    y: {stream: /fmu/out/sensor_combined, field: "accelerometer_m_s2[1]", unit: m/s2}
    z: {stream: /fmu/out/sensor_combined, field: "accelerometer_m_s2[2]", unit: m/s2}
  command:
    # Motors from px4_msgs/ActuatorMotors (control[] 0..1); servos from the hardware's
    # JointState, by name, in degrees.
    motor_port: {stream: /fmu/out/actuator_motors, field: "control[0]"}
    motor_starboard: {stream: /fmu/out/actuator_motors, field: "control[1]"}
    flap_port: {stream: /thor_hw/joint_states, field: "position[name=servo_flap_left]", unit: deg}
    flap_starboard: {stream: /thor_hw/joint_states, field: "position[name=servo_flap_right]", unit: deg}
    wing_port: {stream: /thor_hw/joint_states, field: "position[name=servo_wing_left]", unit: deg}
    wing_starboard: {stream: /thor_hw/joint_states, field: "position[name=servo_wing_right]", unit: deg}
  battery:
    voltage: {stream: /fmu/out/battery_status, field: voltage_v, unit: V}
    current: {stream: /fmu/out/battery_status, field: current_a, unit: A, sign: -1}
free_flight:
  command_above: {motor_port: 0.1}
  z_above_m: 0.15
  bridge_s: 0.3
  min_span_s: 1.0
