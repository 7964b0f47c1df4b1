# THOR-Mini (paper Table A.2). Every value: {value, source}. Units are in the key names.
# "assumed" values were chosen so that the paper's operating points hold; docs/model.md explains each.
name: THOR-Mini
rigid_body:
  mass_kg: {value: 0.540, source: "Table A.2 (Weight 540 g)"}
  inertia_kg_m2:
    value: [[0.0032, 0.0, 0.0], [0.0, 0.0150, 0.0], [0.0, 0.0, 0.0168]]
    source: "assumed: component layout (2 x 55 g F40 motor pods at 0.30 m, 2 x 70 g carbon wings 0.06-0.36 m, 2 x 8 g HS-40 at 0.33 m, collective servo and stack on the axis); Izz > Iyy > Ixx (Sec. 2.2)"
geometry:
  spin_direction: {value: 1, source: "Table 1 configuration A (craft +); + means spin about +z_body"}
  wing_root_radius_m: {value: 0.06, source: "assumed: central fuselage with the collective servo (Fig. 20)"}
  wing_tip_radius_m: {value: 0.36, source: "Table A.2 wing span 300 mm, read as the length of each wing (as for the Spartan), plus the 0.06 m hub"}
  wing_chord_m: {value: 0.16, source: "assumed: Fig. 20 proportions (low aspect ratio carbon wing); sets k_wl by the blade-element sum"}
  motor_radius_m: {value: 0.30, source: "assumed: Fig. 20, motors near the tips"}
  flap_radius_m: {value: 0.32, source: "assumed: flaps as close to the wing tips as possible (Sec. 2.1)"}
  propeller_diameter_m: {value: 0.127, source: "Table A.1: DJI 5048 tri-blade (5 inch)"}
  n_blade_elements: {value: 40, source: "Sec. 2.4: at least 40 blade elements per wing"}
  rest_height_m: {value: 0.08, source: "assumed: CoM height on the landing skids"}
motor:
  thrust_gain_static_n: {value: 9.0, source: "assumed: Tiger F40 Pro II 1600 kv with 5048 tri-blade at 12 V, ~8.5 N static at full throttle"}
  thrust_offset_static_n: {value: -0.45, source: "assumed: Fig. 6 (thrust starts above ~7 % throttle)"}
  thrust_gain_ref_n: {value: 7.0, source: "assumed: Fig. 6, thrust reduced at 10.0-13.2 m/s freestream"}
  thrust_offset_ref_n: {value: -0.55, source: "assumed: Fig. 6 curve at the reference freestream"}
  freestream_ref_m_s: {value: 13.0, source: "assumed: top of the 0-13 m/s range tested in Fig. 6"}
  freestream_design_m_s: {value: 9.6, source: "assumed: hover freestream at the motor, 33 rad/s x 0.30 m x cos(0.262)"}
  torque_gain_nm: {value: 0.110, source: "assumed: Fig. 6 torque panel, ~0.013 N m per N of static thrust for 5 inch props"}
  torque_offset_nm: {value: -0.004, source: "assumed: Fig. 6 torque panel"}
  rps_gain: {value: 400.0, source: "assumed: Fig. 6 RPS panel, ~23 k rpm at full throttle on 3S"}
  rps_offset: {value: 20.0, source: "assumed: Fig. 6 RPS panel (idle)"}
  rotor_inertia_kg_m2: {value: 1.4e-5, source: "assumed: F40 bell (~9e-6) + 5 inch tri-blade (~5e-6)"}
  spin_port: {value: 1, source: "Table 1 configuration A: all THOR prototypes"}
  spin_starboard: {value: 1, source: "Table 1 configuration A: all THOR prototypes"}
hover_aero:
  k_wd: {value: 0.0130, source: "assumed: not given for the Mini; chosen so that the drag torque at 33 rad/s balances the thrust needed for hover out of ground effect (test_params hover closure)"}
  k_wl: {value: 0.00146, source: "assumed: not given for the Mini; blade-element sum rho/2 c sum(x^2 dx) with the chord and radii above"}
  c_ge: {value: 0.15, source: "assumed: Spartan value (Sec. 2.4.2)"}
  k_dd: {value: 1.87, source: "assumed: Spartan value scaled by disc area (0.36/0.5)^2"}
  k_fl: {value: 2.586e-5, source: "assumed: Spartan value (Sec. 2.4.3)"}
  k_fd: {value: 1.850e-5, source: "assumed: Spartan value (Sec. 2.4.3)"}
  c_l_delta_flap: {value: 4.15, source: "assumed: thin-aerofoil flap theory, flap chord ratio 0.3: 2(pi - t + sin t), t = acos(2*0.3-1)"}
  c_d_delta_flap: {value: 0.50, source: "assumed: linearised flap profile drag at small deflection"}
  ground_effect_ratio_max: {value: 2.0, source: "assumed: numerical guard; both ground-effect forms are singular (Eq. 25 at z = R/2)"}
section:
  cl_alpha_per_rad: {value: 4.0, source: "assumed: low-aspect-ratio carbon wing (AR ~ 1.9) with tip plates; with alpha_stall gives C_l(0.262) = 0.98"}
  alpha_stall_rad: {value: 0.40, source: "assumed: low aspect ratio delays stall"}
  stall_blend_order: {value: 4, source: "assumed: sharpness of the stall blend (section.py), soft stall of a thin section at low Re"}
  cd0: {value: 0.020, source: "assumed: thin symmetric section at Re ~ 5e4"}
  cd_alpha2: {value: 0.80, source: "assumed: pre-stall drag rise; C_d(0.262) = 0.088"}
  cd90: {value: 1.80, source: "assumed: flat-plate normal-force coefficient (Hoerner, Fluid-Dynamic Drag)"}
  cm_post_stall: {value: 0.45, source: "assumed: flat plate, centre of pressure moves to mid-chord after stall"}
  cl_delta: {value: 4.15, source: "assumed: thin-aerofoil flap theory (as c_l_delta_flap)"}
  cd_delta: {value: 0.50, source: "assumed: as c_d_delta_flap"}
  cm_delta: {value: -0.70, source: "assumed: thin-aerofoil flap theory, flap chord ratio 0.3"}
actuators:
  has_collective_servo: {value: true, source: "Table A.2: Actuonix P16-P collective servo"}
  hover_wing_angle_rad: {value: 0.262, source: "Table A.2"}
  cruise_wing_angle_rad: {value: 1.5708, source: "INTERFACES.md / Sec. 3.1: wings at pi/2 in cruise"}
  wing_angle_min_rad: {value: 0.0, source: "assumed: collective travel"}
  wing_angle_max_rad: {value: 1.62, source: "assumed: collective travel slightly past pi/2"}
  wing_rate_limit_rad_s: {value: 1.0, source: "assumed: P16-P at ~20 mm/s through the wing horn: 0.262 -> pi/2 in ~1.3 s (FT-a lasts ~2 s, Fig. 22)"}
  wing_time_constant_s: {value: 0.05, source: "assumed: position loop of the linear servo"}
  flap_limit_rad: {value: 0.3927, source: "Eqs. (26)-(27): |u_delta| <= pi/8"}
transition_aero:
  handover_start_rad: {value: 0.45, source: "assumed: hover model (Sec. 2) below, Sec. 3.1 model above 0.9 rad; smoothstep between"}
  handover_end_rad: {value: 0.90, source: "assumed: see handover_start_rad"}
control:
  omega_z_target_rad_s: {value: 33.0, source: "Table A.2"}
  yaw_rate_kp: {value: 0.0820, source: "Table A.2 (omega_z PI gain)"}
  yaw_rate_ki: {value: 0.0120, source: "Table A.2 (omega_z PI gain)"}
  collective_kp: {value: 0.500, source: "Table A.2"}
  cyclic_kp: {value: 0.300, source: "Table A.2"}
environment:
  air_density_kg_m3: {value: 1.18, source: "assumed: Singapore indoor air, 30 C"}
  gravity_m_s2: {value: 9.781, source: "assumed: Singapore latitude"}
  magnetic_field_world_t: {value: [0.0, 4.0e-5, 1.2e-5], source: "assumed: Singapore, ~42 uT, inclination about -17 deg (ENU: north, up components)"}
contact:
  stiffness_n_m: {value: 2000.0, source: "assumed: foam skids, ~2.5 mm static deflection"}
  damping_n_s_m: {value: 60.0, source: "assumed: near-critical damping of the skids"}
  friction_coefficient: {value: 0.6, source: "assumed: foam on floor"}
  spin_friction_radius_m: {value: 0.05, source: "assumed: skid footprint radius"}
  tilt_stiffness_nm_rad: {value: 5.0, source: "assumed: skids level the craft on the ground"}
sensors:
  gyro_noise_rad_s: {value: 0.005, source: "assumed: ICM-20602 class gyro at 500 Hz (PixRacer)"}
  gyro_bias_sigma_rad_s: {value: 0.003, source: "assumed: turn-on bias after calibration"}
  accel_noise_m_s2: {value: 0.05, source: "assumed: MEMS accelerometer at 500 Hz"}
  accel_bias_sigma_m_s2: {value: 0.03, source: "assumed: after calibration"}
  mag_noise_t: {value: 3.0e-7, source: "assumed: HMC5983 class magnetometer"}
  mocap_position_noise_m: {value: 0.0005, source: "assumed: OptiTrack, sub-mm"}
  mocap_attitude_noise_rad: {value: 0.002, source: "assumed: OptiTrack rigid body"}
  imu_rate_hz: {value: 500.0, source: "INTERFACES.md"}
  mag_rate_hz: {value: 100.0, source: "INTERFACES.md"}
  mocap_rate_hz: {value: 120.0, source: "INTERFACES.md"}
