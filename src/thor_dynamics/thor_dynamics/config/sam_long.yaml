# SAM, long wing: the single-wing, single-motor spinning monocopter of the public flight logs
# of Emmanuel555/Monocopter-OCP (../shared/data/monocopter-ocp/README.md, "Vehicle facts").
# Generic monocopter description (thor_dynamics.monocopter). Every leaf: {value, source}.
kind: monocopter
name: SAM-long
mass_kg: {value: 0.058, source: "assumed: OCP_MPC/SAM.py's earliest version (May-June 2025) gives 0.058 kg for the long wing; the later 0.003 is an MPC tuning value. Only lift/mass is identifiable without a force sensor"}
inertia_kg_m2: {value: [[3.0e-4, 0, 0], [0, 8.0e-4, 0], [0, 0, 1.1e-3]], source: "assumed: as the short wing (no mass data for the long wing in the repository) "}
gravity_m_s2: {value: 9.781, source: "assumed: Singapore latitude (SUTD, where the logs were flown)"}
air_density_kg_m3: {value: 1.18, source: "assumed: indoor air, 30 C"}
spin_direction: {value: 1, source: "measured: the tracked point's once-per-revolution wobble turns counter-clockwise seen from above in every G4 file (python -m thor_msgs_py.importers.survey ../shared/data/monocopter-ocp --spin; docs/import.md)"}
rest_height_m: {value: 0.02, source: "README: resting on the floor reads 0.01-0.03 m"}
hover_spin_rad_s: {value: 40.0, source: "README: spin rate about 39-42 rad/s (long), median yawrate without spikes"}
wings:
  - radius_m: {value: 0.16, source: "assumed: centre of lift at 0.7 of the 0.23 m radius (OCP_MPC/SAM.py)"}
    pitch_rad: {value: 0.8727, source: "OCP_MPC/SAM.py: 'AoA' 50 deg (a tuning value of the MPC model)"}
    k_wl: {value: 2.596e-4, source: "calibrated: the median lumped.lift_scale (0.731, 5 logs) of the G4 development logs (python -m thor_dynamics.diagnosis.real_logs ../shared/data/monocopter-ocp), the assumed 3.55e-4 (lift = weight at 40 rad/s) x 0.731; every flight recalibrates it again"}
    k_wd: {value: 1.116e-5, source: "calibrated: the median lumped.drag_scale (1.116, 3 logs) of the G4 development logs (python -m thor_dynamics.diagnosis.real_logs ../shared/data/monocopter-ocp), the assumed 1.0e-5 x 1.116; every flight recalibrates it again"}
motors:
  - actuator: {value: motor, source: "import maps sam_g*: the single motor command motor_actual_cmd / 65535"}
    radius_m: {value: 0.20, source: "assumed: motor near the wing tip (0.23 m)"}
    axis_body: {value: [0.0, 1.0, 0.0], source: "assumed: the motor pushes the wing tangentially, along the wing's motion for a spin about +z"}
    thrust_gain_n: {value: 0.158, source: "calibrated: the median lumped.thrust_scale (0.632, 4 logs) of the G4 development logs (python -m thor_dynamics.diagnosis.real_logs ../shared/data/monocopter-ocp), the assumed 0.25 x 0.632; every flight recalibrates it again"}
    thrust_offset_n: {value: 0.0, source: "assumed: recalibrated by the diagnosis"}
    torque_gain_nm: {value: 0.0, source: "assumed: reaction torque of a small propeller, about the motor axis in the wing plane: no spin torque"}
    torque_offset_nm: {value: 0.0, source: "assumed: see torque_gain_nm"}
    spin: {value: 1, source: "assumed: propeller sense, only enters the reaction torque (zero here)"}
flaps: []
collective: []
sensors:
  position_noise_m: {value: 0.0005, source: "README: mocap position streamed as 16-bit integers x 0.0005 m"}
  attitude_noise_rad: {value: 0.01, source: "assumed: no attitude is logged"}
  gyro_noise_rad_s: {value: 0.5, source: "assumed: yawrate is a per-sample heading difference over the nominal mocap period (README)"}
  gyro_bias_sigma_rad_s: {value: 0.0, source: "assumed: no gyro; the spin rate comes from the mocap heading"}
  tracked_point_radius_m: {value: 0.09, source: "README: a once-per-revolution circle of about 9 cm (long)"}
