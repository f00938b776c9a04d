# Parameters of the ESPCS plant (hydraulics_sim/plants/espcs/model.py): the servo pump
# control system of seed 001 (Yan et al., Processes 2022, 10, 786). The seed gives no
# physical parameter of its rig; this is a consistent set for a bench of that kind: a
# 2 kW-class PMSM servo on a 7.6 cm^3/rev axial piston pump (the displacement the
# appendix's flow map (29) implies), a 63/36 mm single-rod cylinder pressing on a spring
# load, 10 MPa working pressure. SI units throughout.
plant: espcs

# --- servo motor and drive (sec. 3.1), a 2 kW, 3000 rpm PMSM of datasheet kind ---
pole_pairs: 4
stator_resistance_ohm: 0.8
d_inductance_h: 5.0e-3            # a slightly salient rotor: L_d < L_q
q_inductance_h: 6.0e-3
pm_flux_wb: 0.1                   # torque constant 3/2 n_p psi_f = 0.6 N m/A
inertia_kg_m2: 2.0e-3             # rotor, coupling and the pump's rotating group
motor_damping_n_m_s: 2.0e-4       # bearings and the pump's viscous drag
current_limit_a: 30.0             # 18 N m peak (3x rated): 15 MPa across the pump
voltage_limit_v: 300.0            # the inverter's phase voltage at a 565 V DC link
speed_loop_bandwidth_rad_s: 250.0 # the drive's speed loop, 40 Hz
current_loop_bandwidth_rad_s: 3000.0
max_speed_rad_s: 314.0            # 3000 rpm

# --- fixed-displacement axial piston pump (sec. 3.2) ---
displacement_m3_per_rev: 7.577e-6 # p01 of Appendix A's (29): 7.577 cm^3/rev
# the three gaps of sec. 3.2 (Eqs. (13)-(15)); plants/espcs/bench.py sums them into the
# pump's laminar leakage coefficient
pump_gaps:
  viscosity_pa_s: 0.04            # HLP46 at 40 degC
  pistons: 9
  slipper_film_m: 8.0e-6          # (13): h
  slipper_radii_m: [2.5e-3, 5.0e-3]   # r1, r2 of the sealing land
  piston_diameter_m: 1.2e-2       # (14): d
  piston_gap_m: 1.0e-5            # delta_1, radial clearance
  piston_contact_m: 2.0e-2        # L_1
  piston_eccentricity: 0.5        # epsilon
  port_plate_angle_rad: 3.1416    # (15): covering angle of the kidney, half a turn
  port_plate_gap_m: 8.0e-6        # delta_3
  port_plate_radii_m: [1.6e-2, 1.8e-2, 2.4e-2, 2.7e-2]   # r11, r12, r13, r14
  port_plate_coefficient: 1.0     # C_e

# --- oil, lines, orifices and valves (sec. 3.5) ---
bulk_modulus_pa: 1.4e9            # mineral oil with hoses
density_kg_m3: 870.0
port_volume_m3: 1.0e-4            # each pump port with its hose to the damping orifice
low_side_volume_m3: 2.0e-4        # the accumulator's line, valves and the pump's case
orifice_area_m2: 7.07e-6          # damping orifices 13.1/13.2: 3 mm
discharge_coefficient: 0.7
laminar_transition_pa: 2.0e4      # orifices turn laminar below 0.2 bar
check_crack_pa: 3.0e4             # check valves 7.1/7.2: 0.3 bar
check_conductance_m3_s_pa: 5.0e-9 # 0.3 l/s per bar above cracking
relief_crack_pa: 1.2e7            # relief valves 6.1/6.2: 120 bar
relief_gradient_m3_s_pa: 1.0e-9
solenoid_valve_area_m2: 1.26e-5   # solenoid valve 5.2 (rod side to the accumulator), 4 mm, open

# --- cylinder and load (sec. 3.4) ---
piston_area_m2: 3.117e-3          # 63 mm bore
annulus_area_m2: 2.099e-3         # 36 mm rod
stroke_m: 0.2
dead_volume_1_m3: 5.0e-5          # chamber 1 at x = 0, with its port
dead_volume_2_m3: 5.0e-5          # chamber 2 at full stroke, with its port
cylinder_internal_leakage_m3_s_pa: 1.0e-13   # 0.06 l/min at 10 MPa across the piston
cylinder_external_leakage_m3_s_pa: 0.0       # a tight rod seal
moving_mass_kg: 20.0
load_stiffness_n_m: 2.0e6         # the press tool's spring: 10 MPa holds 14 mm
load_damping_n_s_m: 2.0e3

# --- accumulator (sec. 3.3) ---
gas_volume_m3: 1.0e-3             # 1 l bladder accumulator
precharge_pa: 5.0e5               # 5 bar gauge nitrogen
polytropic_index: 1.4             # adiabatic (Eq. (19))
initial_pressure_pa: 1.0e6        # the low side charged to 10 bar before a run

substep_s: 1.25e-4                # the drive's and the solver's substep: 8 kHz, a servo drive's PWM and current-loop rate

# Effects (plants/espcs/model.py): the size each has at scale 1, and those the sim has on.
effects:
  pump_dead_zone: {dead_zone_scale: 1.0}          # Appendix A's (28) as measured
  flow_envelope: {envelope_scale: 1.0}            # Appendix A's (29) as measured
  cylinder_friction: {friction_scale: 1.0}        # Appendix A's (30)-(31) as measured
  speed_fluctuation: {speed_fluctuation_load: 0.02, speed_fluctuation_speed: 0.02}   # rad/s per N m; 2 % of speed
  precharge_error: {precharge_error_pa: 1.0e5}    # 1 bar off
  pump_leakage: {pump_leakage_increase: 0.3}      # a worn pump: 30 % more leakage
enabled_effects: [pump_dead_zone, flow_envelope, cylinder_friction, speed_fluctuation]

tolerances:
  bulk_modulus_pa: [1.19e9, 1.61e9]               # +-15 %
  pump_leakage_coefficient_m3_s_pa: [1.4e-13, 3.2e-13]
  load_stiffness_n_m: [1.8e6, 2.2e6]              # +-10 %
