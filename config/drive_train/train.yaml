# Seed 002's hydrostatic drive train (serial hydraulic hybrid): a primary EP unit on the
# engine shaft and a secondary on the differential, coupled by a high-pressure volume
# (sec. 2.2, (16)-(18)). Seed 002 gives no numbers: each value says where it comes from.
# Each unit is an EP bench unit (config/ep_bench/bench.yaml: its rotating group, control
# valve and effects), with the changes listed under it. Units: SI.
plant: drive_train
model: detailed                # detailed (order 15 as seed 002: 7 + 6 unit states, p_h, T_i; 16 with the vehicle) or reduced (sec. 3)
primary:
  bench: ep_bench/bench.yaml   # the 45 cm^3/rev unit
  parameters:
    swash_min_angle: -0.3051   # rad: over centre as a hydrostatic drive's pump: braking, it motors the engine
    pushing_dead_volume: 1.52e-5   # m^3: the pushing cylinder at mid-stroke at phi = 0 (as the secondary's)
    # (the restoring spring's 0.05 rad neutral stays: the self-supplied unit needs a stroke at rest to build pressure)
secondary:
  bench: ep_bench/bench.yaml
  parameters:
    swash_min_angle: -0.3051   # rad: over centre, pump (braking) or motor (driving) on either side of zero
    restoring_spring_neutral_angle: 0.0   # rad: a centring spring (no displacement at rest)
    pushing_dead_volume: 1.52e-5   # m^3: the pushing cylinder at mid-stroke at phi = 0 (8e-6 + A1 r_a tan(phi_max))
train:
  coupling_volume: 1.0e-3      # m^3, V_h: hoses and manifold between the units (no accumulator, as in (18))
  low_pressure: 2.0e6          # Pa, p_l: a closed circuit's boost pressure (typ. 20-30 bar)
  gear_ratio: 1.0              # i_0: the engine drives the primary directly
  engine_time_constant: 0.1    # s, 1/a_i: a torque-controlled diesel's torque response (typ. 0.05-0.2 s)
  engine_inertia: 0.5          # kg m^2, flywheel and crank of a 100 kW class diesel
  engine_max_speed: 262.0      # rad/s, 2500 rpm: the governor's cut-off (a diesel's rated speed + ~10 %)
  engine_governor_band: 20.0   # rad/s, the torque falls to 0 over the last 190 rpm
  relief_crack_pressure: 3.5e7 # Pa, 350 bar high-pressure relief to the low side (a drive's usual 350-420 bar)
  relief_gradient: 2.0e-9      # m^3/(s Pa), 1e-3 m^3/s per 5 bar: the primary's full flow (1.9e-3 m^3/s at 250 rad/s) within 10 bar
  # the vehicle on the secondary, one mass (beyond the paper; 0 mass: the secondary's speed is an input)
  vehicle_mass: 3500.0         # kg, a 3.5 t delivery van
  wheel_radius: 0.35           # m, 225/75 R16 tyre
  axle_ratio: 4.1              # the differential: 300 rad/s at the secondary = 92 km/h
  rolling_resistance: 0.01     # c_r of a van tyre on asphalt
  drag_area: 0.9               # m^2, c_d A (0.36 x 2.5 m^2)
  air_density: 1.2             # kg/m^3 at 20 degC
initial:
  # at rest, the safe state's equilibrium (a recording's first sample is the plant one step on
  # from it, and the replay starts there): the engine turns when its torque request comes ((17)
  # has no idle governor: it stalls without a request), the vehicle stands
  primary_shaft_speed: 0.0     # rad/s
  secondary_shaft_speed: 0.0   # rad/s
