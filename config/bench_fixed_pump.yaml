# Parameters of the fixed_pump_line plant (hydraulics_sim/plants/fixed_pump_line/plant.py).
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
