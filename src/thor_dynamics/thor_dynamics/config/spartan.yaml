# THOR-Spartan (paper Table A.1). Every value: {value, source}. Units are in the key names.
# "assumed" values were chosen so that the paper's operating points hold; docs/model.md explains each.
name: THOR-Spartan
rigid_body:
  mass_kg: {value: 0.504, source: "Table A.1 (Weight 504 g)"}
  inertia_kg_m2:
    value: [[0.0030, 0.0, 0.0], [0.0, 0.0290, 0.0], [0.0, 0.0, 0.0315]]
    source: "assumed: component layout (2 x 45 g motor pods at 0.40 m, 2 x 60 g foam wings 0.5 m, 2 x 10 g flap servos at 0.45 m, 0.21 g stack on the axis); diagonal as Eq. (4) with Izz > Iyy > Ixx (Sec. 2.2)"
geometry:
  spin_direction: {value: 1, source: "Table 1 configuration A (craft +); + means spin about +z_body"}
  wing_root_radius_m: {value: 0.0, source: "assumed: wings meet at the central stack"}
  wing_tip_radius_m: {value: 0.50, source: "Table A.1 wing span 500 mm, read as the length of each wing: the 10.0-13.2 m/s motor freestream of Sec. 2.3.1 at 28-33 rad/s puts the motor at ~0.40 m from the axis, impossible with a 0.25 m tip radius"}
  wing_chord_m: {value: 0.0692, source: "assumed: the chord for which k_wl = 0.00170 equals the blade-element sum rho/2 c sum(x^2 dx) over 0..R (Eq. 23) at rho = 1.18"}
  motor_radius_m: {value: 0.40, source: "assumed: motor freestream 12.4 m/s at 31 rad/s, inside the 10.0-13.2 m/s of Sec. 2.3.1"}
  flap_radius_m: {value: 0.45, source: "assumed: flaps as close to the wing tips as possible (Sec. 2.1)"}
  propeller_diameter_m: {value: 0.127, source: "Table A.1: DJI 5048 tri-blade (5 inch)"}
  n_blade_elements: {value: 40, source: "Sec. 2.4: at least 40 blade elements per wing"}
  rest_height_m: {value: 0.06, source: "assumed: CoM height on the landing skids"}
motor:
  thrust_gain_static_n: {value: 6.5, source: "assumed: Fig. 6 shape (5048 tri-blade on a 2305 motor at 12 V, ~6 N at full throttle without freestream)"}
  thrust_offset_static_n: {value: -0.45, source: "assumed: Fig. 6 (thrust starts above ~7 % throttle)"}
  thrust_gain_ref_n: {value: 4.6, source: "assumed: Fig. 6, thrust reduced at 10.0-13.2 m/s freestream"}
  thrust_offset_ref_n: {value: -0.55, source: "assumed: Fig. 6 curve at the reference freestream"}
  freestream_ref_m_s: {value: 13.0, source: "assumed: top of the 0-13 m/s range tested in Fig. 6"}
  freestream_design_m_s: {value: 12.0, source: "assumed: hover freestream at the motor, 31 rad/s x 0.40 m x cos(0.262), the curve the paper picks (Sec. 2.3.1)"}
  torque_gain_nm: {value: 0.080, source: "assumed: Fig. 6 torque panel, ~0.013 N m per N of static thrust for 5 inch props"}
  torque_offset_nm: {value: -0.004, source: "assumed: Fig. 6 torque panel"}
  rps_gain: {value: 380.0, source: "assumed: Fig. 6 RPS panel, ~23 k rpm at full throttle on 3S"}
  rps_offset: {value: 20.0, source: "assumed: Fig. 6 RPS panel (idle)"}
  rotor_inertia_kg_m2: {value: 1.1e-5, source: "assumed: 2305 bell (~6e-6) + 5 inch tri-blade (~5e-6)"}
  spin_port: {value: 1, source: "Table 1 configuration A: all THOR prototypes"}
  spin_starboard: {value: 1, source: "Table 1 configuration A: all THOR prototypes"}
hover_aero:
  k_wd: {value: 0.0079, source: "Sec. 2.4.1, Eq. (21), fitted in Fig. 10"}
  k_wl: {value: 0.00170, source: "Sec. 2.4.2, Eq. (23), fitted in Fig. 11"}
  c_ge: {value: 0.15, source: "Sec. 2.4.2, Eq. (25)"}
  k_dd: {value: 3.889, source: "Sec. 2.4.2, Eq. (24)"}
  k_fl: {value: 2.586e-5, source: "Sec. 2.4.3, Eq. (26), fitted in Fig. 13"}
  k_fd: {value: 1.850e-5, source: "Sec. 2.4.3, Eq. (27), fitted in Fig. 13"}
  c_l_delta_flap: {value: 4.15, source: "assumed: thin-aerofoil flap theory, flap chord ratio 0.3: 2(pi - t + sin t), t = acos(2*0.3-1)"}
  c_d_delta_flap: {value: 0.50, source: "assumed: linearised flap profile drag at small deflection"}
  ground_effect_ratio_max: {value: 2.0, source: "assumed: numerical guard; both ground-effect forms are singular (Eq. 25 at z = R/2)"}
section:
  cl_alpha_per_rad: {value: 4.3, source: "assumed: below the lifting-line slope 2 pi AR/(AR+2) = 4.96 for AR = R/c = 7.5 (low Re); gives C_l(0.262) = 1.05, for which hover out of ground effect needs omega_z > 33 rad/s, so the 28-33 rad/s hovers of Sec. 2.4 sit in ground effect"}
  alpha_stall_rad: {value: 0.35, source: "assumed: soft stall of a thin section at Re ~ 5e4, chosen with cl_alpha so that Eq. (23) with k_wl closes the hover lift balance in ground effect (docs/model.md)"}
  stall_blend_order: {value: 4, source: "assumed: sharpness of the stall blend (section.py), soft stall of a thin section at low Re"}
  cd0: {value: 0.020, source: "assumed: thin symmetric section at Re ~ 5e4"}
  cd_alpha2: {value: 0.80, source: "assumed: pre-stall drag rise; C_d(0.262) = 0.080"}
  cd90: {value: 1.80, source: "assumed: flat-plate normal-force coefficient (Hoerner, Fluid-Dynamic Drag)"}
  cm_post_stall: {value: 0.45, source: "assumed: flat plate, centre of pressure moves to mid-chord after stall"}
  cl_delta: {value: 4.15, source: "assumed: thin-aerofoil flap theory (as c_l_delta_flap)"}
  cd_delta: {value: 0.50, source: "assumed: as c_d_delta_flap"}
  cm_delta: {value: -0.70, source: "assumed: thin-aerofoil flap theory, flap chord ratio 0.3"}
actuators:
  has_collective_servo: {value: false, source: "Table A.1: wing collective servo none (wing locked at 0.262 rad)"}
  hover_wing_angle_rad: {value: 0.262, source: "Table A.1"}
  cruise_wing_angle_rad: {value: 0.262, source: "Table A.1: the Spartan cannot transform"}
  wing_angle_min_rad: {value: 0.262, source: "Table A.1: wing locked"}
  wing_angle_max_rad: {value: 0.262, source: "Table A.1: wing locked"}
  wing_rate_limit_rad_s: {value: 1.0, source: "unused: no collective servo"}
  wing_time_constant_s: {value: 0.1, source: "unused: no collective servo"}
  flap_limit_rad: {value: 0.3927, source: "Eqs. (26)-(27): |u_delta| <= pi/8"}
transition_aero:
  handover_start_rad: {value: 0.45, source: "assumed: hover model (Sec. 2) below, Sec. 3.1 model above 0.9 rad; smoothstep between"}
  handover_end_rad: {value: 0.90, source: "assumed: see handover_start_rad"}
control:
  omega_z_target_rad_s: {value: 31.0, source: "Table A.1"}
  yaw_rate_kp: {value: 0.0820, source: "Table A.1 (omega_z PI gain)"}
  yaw_rate_ki: {value: 0.0400, source: "Table A.1 (omega_z PI gain)"}
  collective_kp: {value: 0.500, source: "Table A.1"}
  cyclic_kp: {value: 0.300, source: "Table A.1"}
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
