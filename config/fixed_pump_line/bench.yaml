# Parameters of the fixed_pump_line plant (hydraulics_sim/plants/fixed_pump_line/plant.py).
plant: fixed_pump_line              # the plant this file is for (the gap diagnosis picks its model by it)
# A small bench: 45 cm^3/rev at 1500 rpm (157 rad/s) gives 1.125e-3 m^3/s (67.5 l/min).
displacement_m3_per_rev: 4.5e-5     # 45 cm^3/rev, typical mid-size axial piston unit
line_volume_m3: 2.0e-3              # 2 l of hose and manifold between pump and load valve
bulk_modulus_pa: 1.6e9              # mineral oil HLP46, effective value with hoses (datasheet-typical 1.4-1.8 GPa)
density_kg_m3: 860.0                # HLP46 at 40 degC
discharge_coefficient: 0.61         # sharp-edged orifice (textbook)
load_valve_area_m2: 2.0e-5          # 20 mm^2 full opening: 36 bar at full flow and full opening
relief_crack_pa: 2.5e7              # 250 bar
relief_gradient_m3_s_pa: 5.0e-10    # 1.0e-3 m^3/s per 20 bar above cracking
drive_time_constant_s: 0.05         # speed loop of the electric prime mover
initial_pressure_pa: 0.0
# Effects (hydraulics_sim/plants/fixed_pump_line/model.py): the size the gap diagnosis
# fits each one's scale from (scale 1), and those the sim has on (none: the nominal line).
effects:
  pump_leakage: {pump_leakage_coefficient: 2.0e-12}   # m^3/(s Pa): 4.4 % of full flow at 250 bar
  entrained_air: {air_fraction: 0.01}                 # 1 % air by volume at atmospheric pressure
  drive_speed_droop: {drive_speed_droop: 0.02}        # rad/s per N m: 3.6 rad/s (2.3 %) at 250 bar
enabled_effects: []
# What this file is least sure of, with the range a real rig's value may take (SI): the
# recalibration of the gap diagnosis stays inside these bands.
tolerances:
  bulk_modulus_pa: [1.36e9, 1.84e9]                   # +-15 %: hoses, air, temperature
  discharge_coefficient: [0.55, 0.67]                 # +-10 %, sharp-edged orifice
  drive_time_constant_s: [0.025, 0.1]                 # the drive's speed loop, x2 either way
