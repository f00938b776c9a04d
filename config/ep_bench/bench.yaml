# Reference bench: EP axial piston pump (seed 002) of 45 cm^3/rev at 1500 rpm,
# up to 300 bar, on a bench with line volume, load throttle, relief valve and a
# cylinder. Seed 002 gives no numbers: each value says where it comes from.
# "derived" values follow from the others (the arithmetic is in the comment).
# Units: SI throughout. Parameter names: hydraulics_sim/plants/ep_bench/layout.py.
model: detailed              # detailed (seed 002 sec. 2.1) or reduced (sec. 3)
parameters:
  # fluid: HLP46 mineral oil at 40 degC
  bulk_modulus: 1.6e9                # Pa, effective incl. steel lines (datasheet-typical 1.4-1.8 GPa)
  density: 860.0                     # kg/m^3, HLP46 datasheet
  tank_pressure: 0.0                 # Pa gauge
  orifice_transition_pressure: 5.0e4 # Pa, laminar-turbulent smoothing of the orifice law (numerical choice)
  cavitation_pressure: -0.9e5        # Pa gauge (10 kPa abs): gas release/cavitation floor of mineral oil, the usual 0.1 bar abs
  # rotating group
  n_pistons: 9                       # typical for axial piston units of this size
  piston_pitch_radius: 0.035         # m, typical for 45 cm^3/rev
  piston_area: 2.27e-4               # m^2, 17 mm piston
  piston_mass: 0.06                  # kg, piston with slipper
  swash_inertia: 1.5e-3              # kg m^2, cradle swash plate (estimate)
  barrel_inertia: 4.0e-3             # kg m^2, barrel + shaft (datasheet-typical for 45 cc)
  swash_max_angle: 0.3051            # rad, derived: tan = 45e-6 / (2 * 9 * 0.035 * 2.27e-4) -> 17.5 deg
  swash_min_angle: 0.0               # rad, Vg_min stop of an open-circuit pump
  swivel_torque_coefficient: -6.0e-7 # N m/Pa, destroking, 18 N m at 300 bar (estimate, sign per Manring 2005)
  swash_viscous_friction: 0.5        # N m s/rad, bearing (estimate)
  # displacement system (pushing cylinder A1, pulling cylinder A2)
  actuator_radius: 0.06              # m
  pushing_area: 3.8e-4               # m^2, 22 mm piston
  pulling_area: 1.54e-4              # m^2, 14 mm piston
  pushing_mass: 0.08                 # kg
  pulling_mass: 0.05                 # kg
  pushing_dead_volume: 8.0e-6        # m^3, chamber and bore at phi = 0
  restoring_spring_rate: 1.5e4       # N/m, seed 002 (5)
  restoring_spring_pretension: 100.0 # N, seed 002 (5)
  restoring_spring_sharpness: 200.0  # 1/rad, kappa of the tanh in (5)
  restoring_spring_neutral_angle: 0.05 # rad, keeps ~16 % displacement at rest so the self-supplied unit can build pressure
  # EP control valve
  valve_discharge_coefficient: 0.65  # sharp-edged spool port (McCloy & Martin)
  valve_area_gradient: 3.0e-3        # m^2/m, 3 mm^2 at the 1 mm stroke
  spool_max_stroke: 1.0e-3           # m
  spool_mass: 0.02                   # kg
  centering_spring_rate: 1.0e4       # N/m
  spool_viscous_damping: 40.0        # N s/m, overdamped spool (epsilon = m/k_v = 0.5 ms, seed 002 (19))
  feedback_spring_rate: 5.0e3        # N/m
  feedback_radius: 0.04              # m
  magnet_force_gain: 50.0            # N/A, proportional solenoid; full stroke at 1.2 A (EP map (15))
  coil_resistance: 10.0              # ohm, 24 V solenoid class
  coil_inductance: 0.05              # H, 5 ms coil time constant
  jet_angle: 1.2043                  # rad, 69 deg (seed 000, sharp-edged spool)
  # bench
  drive_time_constant: 0.05          # s, speed-controlled electric drive
  line_volume: 2.0e-3                # m^3, hoses and manifold
  load_valve_discharge_coefficient: 0.61
  load_valve_area: 2.0e-5            # m^2, 36 bar at full flow through the full opening
  relief_crack_pressure: 3.2e7       # Pa, 320 bar, above the 300 bar working range
  relief_gradient: 5.0e-10           # m^3/(s Pa), 1e-3 m^3/s per 20 bar
  directional_valve_area: 1.0e-5     # m^2
  cylinder_area_a: 1.963e-3          # m^2, 50 mm bore
  cylinder_area_b: 1.347e-3          # m^2, 28 mm rod
  cylinder_stroke: 0.3               # m
  cylinder_dead_volume_a: 5.0e-5     # m^3, incl. hose
  cylinder_dead_volume_b: 5.0e-5     # m^3
  load_mass: 200.0                   # kg
  load_force: 5000.0                 # N, external load on the rod
  cylinder_viscous_friction: 2000.0  # N s/m
# Magnitudes each unmodelled effect takes when it is switched on (see
# hydraulics_sim/effects.py for the equations and the neutral values).
effects:
  spool_friction: {spool_static_friction: 6.0, spool_coulomb_friction: 4.0, spool_stribeck_coefficient: 1.0e3}
  swash_friction: {swash_coulomb_friction: 1.5}
  valve_deadband: {valve_overlap: 1.0e-4, valve_leak_area: 3.0e-9}
  volumetric_loss: {leak_p: 1.5e-12, leak_pw: 1.0e-15, leak_w: 0.0}   # ~5 % of full flow at 300 bar
  torque_loss: {torque_loss_0: 2.0, torque_loss_w: 0.01, torque_loss_p: 2.5e-7, torque_loss_pw: 0.0}   # ~95 % mechanical efficiency at 300 bar
  flow_forces: {flow_force_factor: 1.0}
  feedback_offset: {feedback_offset_force: 3.0}
  entrained_air: {air_fraction: 0.01}
  # (shape keys an entry may set: cylinder_stribeck_velocity, cylinder_stribeck_exponent, and
  # cylinder_bristle_stiffness [N/m] with cylinder_bristle_damping [N s/m] for LuGre's dynamic
  # friction; the stiffness at 0, the default, is the static Stribeck map)
  cylinder_friction: {cylinder_coulomb_friction: 300.0, cylinder_static_friction: 500.0}
  cylinder_leakage: {cylinder_internal_leakage: 1.0e-12, cylinder_external_leakage: 0.0}
  drive_speed_ripple: {speed_ripple_amplitude: 0.01}
  sensor_delay: {delay_s: 0.002}
  sensor_noise: {relative_std: 0.002}
  sensor_quantisation: {bits: 12}
# Effects on in this configuration (the rest sit at their neutral values).
enabled_effects: [flow_forces, valve_deadband, volumetric_loss, torque_loss]
# What this file is least sure of, with the range a real rig's value may take (SI,
# datasheet-style tolerances). The gap diagnosis's recalibration stays inside these
# bands and reports a value that ends on a bound ("the bench file's X looks wrong").
tolerances:
  bulk_modulus: [1.36e9, 1.84e9]              # +-15 %: entrained air, hoses, temperature
  load_valve_discharge_coefficient: [0.55, 0.67]  # +-10 %, sharp-edged orifice
  magnet_force_gain: [45.0, 55.0]             # +-10 %: solenoid and amplifier spread
  restoring_spring_pretension: [80.0, 120.0]  # +-20 %: spring preload
  swash_viscous_friction: [0.1, 2.5]          # N m s/rad, an estimate: x5 either way
  cylinder_viscous_friction: [500.0, 8000.0]  # N s/m, an estimate: x4 either way
  drive_time_constant: [0.001, 0.1]           # s: a drive that imposes the speed to a soft one
