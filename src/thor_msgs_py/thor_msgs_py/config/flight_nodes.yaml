# Parameters of the THOR flight graph in ros__parameters form (docs/nodes.md).
#   thor-sim-node --ros-args --params-file src/thor_msgs_py/config/flight_nodes.yaml
#   thor-launch flight --out bags/x --params-file src/thor_msgs_py/config/flight_nodes.yaml
# The launcher's own options (vehicle, seed, mode, duration, ...) come after the file on
# the command line and win; the file is for what the launcher has no option for.
thor_sim:
  ros__parameters:
    vehicle: spartan
    scenario: hover
    mode: lockstep
    control_rate_hz: 250.0       # /clock, /thor/sim/tick and commands, Hz
    imu_rate_hz: 500.0           # INTERFACES.md default rates
    mag_rate_hz: 100.0
    mocap_rate_hz: 120.0
    ground_truth_rate_hz: 250.0
    integrator: rk4-mid
    command_timeout_s: 1.0       # lockstep: wall time to wait for a tick's command
    start_timeout_s: 30.0
thor_controller:
  ros__parameters:
    vehicle: spartan
    scenario: hover
    control_rate_hz: 250.0
    sensor_wait_s: 0.5           # lockstep: wall time to wait for a tick's sensor samples
