"""Names and order of the EP bench's states, inputs and parameters.

The compiled model works on plain float arrays; this module is the one place
that says which slot holds what, with its SI unit. Parameter *values* live in
config/ep_bench/bench.yaml; effect parameters (switched off at their neutral value)
are declared in :mod:`hydraulics_sim.plants.ep_bench.effects`.
"""
from __future__ import annotations

# --- states y -------------------------------------------------------------------
STATES = (
    ("swash_angle", "rad"),           # phi_s, seed 002 (3a)
    ("swash_rate", "rad/s"),          # omega_s, (3b)
    ("control_pressure", "Pa"),       # p_a, pushing cylinder, (7)
    ("coil_current", "A"),            # i, (11)
    ("spool_position", "m"),          # s_v, (12a)
    ("spool_velocity", "m/s"),        # w_v, (12b)
    ("pump_pressure", "Pa"),          # p_h, line volume, (18)
    ("drive_speed", "rad/s"),         # omega_c, speed-controlled drive
    ("cylinder_position", "m"),       # y, seed 001 sec. 3.4
    ("cylinder_velocity", "m/s"),
    ("cylinder_pressure_a", "Pa"),    # p_1, cap side
    ("cylinder_pressure_b", "Pa"),    # p_2, rod side
    ("shaft_angle", "rad"),           # theta_c, for the drive speed ripple (wrapped to 2 pi)
    ("cylinder_bristle_deflection", "m"),  # z of the cylinder's LuGre friction (model.cylinder_friction); 0 unless on
)
N_STATES = len(STATES)
S = {name: i for i, (name, _unit) in enumerate(STATES)}

# --- inputs u (the command message, in this order) --------------------------------
INPUTS = ("valve_voltage", "drive_speed_setpoint", "load_valve_opening", "directional_valve", "enable")
N_INPUTS = len(INPUTS)
U = {name: i for i, name in enumerate(INPUTS)}

# --- parameters p ---------------------------------------------------------------------
# (name, unit). Nominal physics first, then the effect terms (neutral value in effects.py).
PHYSICS = (
    ("model_reduced", "1"),           # 0: detailed model (seed 002 sec. 2.1), 1: reduced (sec. 3)
    # fluid
    ("bulk_modulus", "Pa"), ("density", "kg/m^3"), ("tank_pressure", "Pa"), ("orifice_transition_pressure", "Pa"),
    ("cavitation_pressure", "Pa"),  # gauge; floor of every oil volume's pressure
    # rotating group, seed 002 (2), (4), (9)
    ("n_pistons", "1"), ("piston_pitch_radius", "m"), ("piston_area", "m^2"), ("piston_mass", "kg"),
    ("swash_inertia", "kg*m^2"), ("barrel_inertia", "kg*m^2"), ("swash_max_angle", "rad"),
    ("swash_min_angle", "rad"),
    ("swivel_torque_coefficient", "N*m/Pa"), ("swash_viscous_friction", "N*m*s/rad"),
    # displacement system, seed 002 (4a), (5), (7)
    ("actuator_radius", "m"), ("pushing_area", "m^2"), ("pulling_area", "m^2"),
    ("pushing_mass", "kg"), ("pulling_mass", "kg"), ("pushing_dead_volume", "m^3"),
    ("restoring_spring_rate", "N/m"), ("restoring_spring_pretension", "N"), ("restoring_spring_sharpness", "1/rad"),
    ("restoring_spring_neutral_angle", "rad"),
    # control valve, seed 002 (8), (11)-(14)
    ("valve_discharge_coefficient", "1"), ("valve_area_gradient", "m^2/m"), ("spool_max_stroke", "m"),
    ("spool_mass", "kg"), ("centering_spring_rate", "N/m"), ("spool_viscous_damping", "N*s/m"),
    ("feedback_spring_rate", "N/m"), ("feedback_radius", "m"), ("magnet_force_gain", "N/A"),
    ("coil_resistance", "ohm"), ("coil_inductance", "H"), ("jet_angle", "rad"),
    # bench: drive, line, load valve, relief
    ("drive_time_constant", "s"), ("line_volume", "m^3"), ("load_valve_discharge_coefficient", "1"),
    ("load_valve_area", "m^2"), ("relief_crack_pressure", "Pa"), ("relief_gradient", "m^3/(s*Pa)"),
    # bench: directional valve and cylinder, seed 001 sec. 3.4
    ("directional_valve_area", "m^2"), ("cylinder_area_a", "m^2"), ("cylinder_area_b", "m^2"),
    ("cylinder_stroke", "m"), ("cylinder_dead_volume_a", "m^3"), ("cylinder_dead_volume_b", "m^3"),
    ("load_mass", "kg"), ("load_force", "N"), ("cylinder_viscous_friction", "N*s/m"),
)
EFFECT_PARAMETERS = (
    # spool_friction, seed 002 (12b)
    ("spool_static_friction", "N"), ("spool_coulomb_friction", "N"), ("spool_stribeck_coefficient", "s^2/m^2"),
    ("spool_friction_velocity", "m/s"), ("spool_stribeck_exponent", "1"),
    # swash_friction, seed 002 (4a)
    ("swash_coulomb_friction", "N*m"),
    # valve_deadband, seed 002 (8) and Fig. 4
    ("valve_overlap", "m"), ("valve_leak_area", "m^2"),
    # volumetric_loss, seed 002 (9), polynomial as (6)
    ("leak_p", "m^3/(s*Pa)"), ("leak_pw", "m^3/(s*Pa*rad/s)"), ("leak_w", "m^3/rad"),
    ("leak_turbulent", "m^3/(s*Pa^0.5)"),
    # torque_loss, seed 002 (6)
    ("torque_loss_0", "N*m"), ("torque_loss_w", "N*m*s/rad"), ("torque_loss_p", "N*m/Pa"), ("torque_loss_pw", "N*m*s/(Pa*rad)"),
    # flow_forces, seed 002 (13): 1 = full jet force
    ("flow_force_factor", "1"),
    # feedback_offset, seed 002 (14)
    ("feedback_offset_force", "N"),
    # entrained_air
    ("air_fraction", "1"), ("air_polytropic_index", "1"),
    # cylinder_friction (Stribeck)
    ("cylinder_coulomb_friction", "N"), ("cylinder_static_friction", "N"), ("cylinder_stribeck_velocity", "m/s"),
    ("cylinder_stribeck_exponent", "1"),
    # ... as LuGre dynamic friction (Canudas de Wit et al. 1995): bristle stiffness sigma_0 (0: the
    # static Stribeck map above) and micro-damping sigma_1
    ("cylinder_bristle_stiffness", "N/m"), ("cylinder_bristle_damping", "N*s/m"),
    # cylinder_leakage, seed 001 sec. 3.4
    ("cylinder_internal_leakage", "m^3/(s*Pa)"), ("cylinder_external_leakage", "m^3/(s*Pa)"),
    # drive_speed_ripple
    ("speed_ripple_amplitude", "1"), ("speed_ripple_order", "1/rev"),
)
# Derived from the physics by ep_bench.derive(), never set by hand: what every right-hand
# side evaluation would otherwise compute again (a tangent, a cosine, a root).
DERIVED = (
    ("tan_restoring_spring_neutral_angle", "1"),   # tan(phi_hat), seed 002 (5)
    ("jet_force_coefficient", "1"),                # 2 alpha_v cos(phi_jet), seed 002 (13)
    ("orifice_coefficient", "m^1.5/kg^0.5"),       # sqrt(2 / rho), seed 002 (8), seed 000 (2)
    ("air_inverse_polytropic_index", "1"),         # 1 / n of the entrained-air law (effective_bulk_modulus)
    ("tan_swash_max_angle", "1"),                  # tan(phi_max): alpha = tan(phi) / tan(phi_max) (outputs)
)
PARAMETERS = PHYSICS + EFFECT_PARAMETERS + DERIVED
N_PARAMS = len(PARAMETERS)
P = {name: i for i, (name, _unit) in enumerate(PARAMETERS)}
