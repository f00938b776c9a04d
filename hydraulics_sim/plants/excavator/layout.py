"""Names and order of the load-sensing pump's states, inputs and parameters (SI units).

The control piston's stroke ``x_c`` runs from 0 (the swash plate at its maximum angle, where
the barrel forces and the bias hold it) to ``control_piston_stroke`` (zero displacement).
The flow compensator (FC) and the pressure compensator (PC) are in series, as in the
usual load-sensing control block: the FC meters pump pressure into, or drains to tank,
the line to the PC; the PC at rest passes that line on to the control piston and, above
its set pressure, connects pump pressure to the control piston itself.
"""
from __future__ import annotations

STATES = (
    ("pump_pressure", "Pa"),            # p_s, the pump's outlet volume, (1)
    ("fc_line_pressure", "Pa"),         # p_f, the line from the FC to the PC, (1)
    ("control_pressure", "Pa"),         # p_c, the control piston's chamber, (1) with dV/dt = A_c v_c
    ("control_piston_position", "m"),   # x_c, 0 at the maximum swash angle
    ("control_piston_velocity", "m/s"),
    ("fc_spool_position", "m"),         # x_fc, 0 with the springs at their preload
    ("fc_spool_velocity", "m/s"),
    ("pc_spool_position", "m"),         # x_pc
    ("pc_spool_velocity", "m/s"),
)
N_STATES = len(STATES)
S = {name: i for i, (name, _unit) in enumerate(STATES)}

INPUTS = (
    "load_orifice_area",   # m^2, the stand's ball valve (the control orifice) from p_s to the load
    "load_pressure",       # Pa, downstream of the ball valve: the stand's proportional relief valve
                           # holds it, and the LS line senses it (sensor P3)
    "shaft_speed",         # rad/s, the prime mover (1000 rpm in the paper)
)
N_INPUTS = len(INPUTS)
U = {name: i for i, name in enumerate(INPUTS)}

PARAMETERS = (
    # fluid (ISO VG 46 at 40 degC)
    ("bulk_modulus", "Pa"), ("density", "kg/m^3"), ("kinematic_viscosity", "m^2/s"),
    ("tank_pressure", "Pa"),
    # orifices (2): Cd_max tanh(2 lambda / lambda_crit), lambda the flow number (AMESim's law)
    ("discharge_coefficient", "1"), ("critical_flow_number", "1"),
    # pump
    ("max_displacement", "m^3/rad"), ("max_swash_angle", "rad"), ("pump_volume", "m^3"),
    ("drain_orifice_area", "m^2"),      # element 13: internal leakage to the case
    ("relief_crack_pressure", "Pa"), ("relief_gradient", "m^3/(s*Pa)"),   # the main relief valve
    # control piston and the grey-box balance (6)/(7)
    ("control_piston_area", "m^2"), ("control_piston_stroke", "m"), ("control_dead_volume", "m^3"),
    ("control_piston_mass", "kg"), ("control_piston_damping", "N*s/m"),
    ("balance_gain_at_stop", "1"),      # 0.362 of (6)
    ("balance_offset_at_stop", "Pa"),   # 6.02 bar of (6)
    ("balance_correction", "1"),        # 0.644: the gain off the stop is 0.644 * 0.362 = 0.233 of (7)
    ("balance_offset_running", "Pa"),   # 8.50 bar of (7)
    ("balance_switch_travel", "m"),     # the travel over which (6) gives way to (7)
    ("bleed_orifice_area", "m^2"),      # S1: the control line to tank
    # flow compensator
    ("fc_area", "m^2"), ("fc_mass", "kg"), ("fc_spring_rate", "N/m"), ("fc_spring_preload", "N"),
    ("fc_snubber_rate", "N/m"), ("fc_snubber_travel", "m"),   # the second spring from this travel on
    ("fc_supply_opening", "m"),         # P -> line opens above this travel (3.90 mm)
    ("fc_tank_closing", "m"),           # line -> T is open below this travel
    ("fc_port_width", "m"), ("fc_stroke", "m"), ("fc_line_volume", "m^3"),
    ("fc_static_friction", "N"), ("fc_coulomb_friction", "N"), ("fc_stribeck_velocity", "m/s"),
    ("fc_viscous_friction", "N*s/m"),
    # annular leakage past the FC's metering land (3)
    ("fc_radius", "m"), ("fc_clearance", "m"), ("fc_land_length", "m"),
    # pressure compensator
    ("pc_area", "m^2"), ("pc_mass", "kg"), ("pc_spring_rate", "N/m"), ("pc_spring_preload", "N"),
    ("pc_supply_opening", "m"),         # P -> control piston opens above this travel (2.10 mm)
    ("pc_pass_closing", "m"),           # the FC line -> control piston passage is open below this
    ("pc_port_width", "m"), ("pc_stroke", "m"),
    ("control_orifice_area", "m^2"),   # the damping orifice in the line to the control piston (the PC's passage)
    ("pc_static_friction", "N"), ("pc_coulomb_friction", "N"), ("pc_stribeck_velocity", "m/s"),
    ("pc_viscous_friction", "N*s/m"),
    # numerics
    ("flow_force_angle", "rad"),        # 69 degrees (5)
    ("stick_velocity", "m/s"),          # the regularised sign of the friction (Karnopp's band)
    ("stop_stiffness", "N/m"), ("stop_damping", "N*s/m"),
    # unmodelled effects beyond the paper's model (effects.py; each 0 is off exactly, the
    # FC's and PC's static and Coulomb friction above are effects too)
    ("swash_coulomb_friction", "N"),    # on the control piston: the swash plate's bearings and slippers
    ("compensator_leakage", "m^3/(s*Pa)"),   # worn FC/PC lands: laminar, the outlet into the control chamber
    ("air_fraction", "1"),              # entrained air's volume fraction at atmospheric pressure
    ("air_polytropic_index", "1"),      # its compression's n (1 isothermal .. 1.4 adiabatic)
    ("ls_line_time_constant", "s"),     # the LS line from the shuttle network to the FC as a first-order lag
)
N_PARAMS = len(PARAMETERS)
P = {name: i for i, (name, _unit) in enumerate(PARAMETERS)}
