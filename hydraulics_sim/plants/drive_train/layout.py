"""Names and order of the drive train's states, inputs and parameters (SI units).

The parameter vector ``p`` is three blocks: the primary unit's EP parameters
(:data:`hydraulics_sim.plants.ep_bench.layout.PARAMETERS`), the secondary unit's, then
the train's own (:data:`TRAIN`). Each unit's six states are in the EP bench's order, so
that its right-hand side is the bench's (``ep_bench.model.unit_part``).
"""
from __future__ import annotations

from hydraulics_sim.plants.ep_bench.layout import N_PARAMS as N_UNIT_PARAMS

UNIT_STATES = (("swash_angle", "rad"), ("swash_rate", "rad/s"), ("control_pressure", "Pa"),
               ("coil_current", "A"), ("spool_position", "m"), ("spool_velocity", "m/s"))
N_UNIT_STATES = len(UNIT_STATES)
STATES = (
    *((f"{name}_1", unit) for name, unit in UNIT_STATES),   # primary unit, on the engine shaft
    *((f"{name}_2", unit) for name, unit in UNIT_STATES),   # secondary unit, on the differential
    ("primary_shaft_speed", "rad/s"),   # omega_c1, (16)
    ("high_pressure", "Pa"),            # p_h, the coupling volume, (18)
    ("engine_torque", "N*m"),           # T_i, the torque-controlled engine, (17)
    ("secondary_shaft_speed", "rad/s"),  # omega_c2: the one-mass vehicle (beyond the paper); with
                                         # vehicle_mass 0 it follows the input of the same name
)
N_STATES = len(STATES)
S = {name: i for i, (name, _unit) in enumerate(STATES)}
PRIMARY, SECONDARY = 0, N_UNIT_STATES   # offsets of the units' states in y

INPUTS = (
    "valve_voltage_1",           # V, the primary unit's EP valve
    "valve_voltage_2",           # V, the secondary's (a bipolar current: it swivels across zero)
    "engine_torque_request",     # N*m, hat T_i of (17), at the engine shaft
    "secondary_shaft_speed",     # rad/s, omega_c2 imposed (seed 002 sec. 2.2: a measured input), used when
                                 # vehicle_mass is 0; with a vehicle it is the vehicle's (a state)
    "enable",                    # 1: the commands apply; 0: no valve current, no engine torque request
)
N_INPUTS = len(INPUTS)
U = {name: i for i, name in enumerate(INPUTS)}

TRAIN = (
    ("coupling_volume", "m^3"),        # V_h of (18)
    ("low_pressure", "Pa"),            # p_l, the constant low-pressure side (boost)
    ("gear_ratio", "1"),               # i_0 of (16): the engine's torque at the primary shaft is i_0 T_i
    ("engine_time_constant", "s"),     # 1 / a_i of (17)
    ("engine_inertia", "kg*m^2"),      # at the engine shaft; reflected as i_0^2 J_e onto the primary shaft
    ("engine_max_speed", "rad/s"),     # the governor's cut-off (beyond the paper): no torque above it
    ("engine_governor_band", "rad/s"), # ... falling linearly to 0 over this band below it
    ("relief_crack_pressure", "Pa"),   # the high-pressure relief valve to the low side (beyond the paper)
    ("relief_gradient", "m^3/(s*Pa)"),
    # the one-mass vehicle on the secondary (beyond the paper; 0 mass: its speed is an input)
    ("vehicle_mass", "kg"), ("wheel_radius", "m"), ("axle_ratio", "1"),   # omega_c2 = axle_ratio v / r_w
    ("rolling_resistance", "1"), ("drag_area", "m^2"), ("air_density", "kg/m^3"),
)
N_TRAIN = len(TRAIN)
T = {name: i for i, (name, _unit) in enumerate(TRAIN)}
UNIT_1, UNIT_2, TRAIN_AT = 0, N_UNIT_PARAMS, 2 * N_UNIT_PARAMS   # the blocks of p
N_PARAMS = 2 * N_UNIT_PARAMS + N_TRAIN
