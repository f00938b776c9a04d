"""Right-hand side of seed 002's hydrostatic drive train, ``rhs(t, y, u, p, dy)``.

Two EP axial piston units (each the EP bench's unit, :func:`ep_bench.model.unit_part`:
coil (11), control valve (8), (10), (13), spool (12), swash plate (3), pushing cylinder
(7); reduced model (20), (23), (25)) share the high-pressure volume of (18). The primary
sits on the engine shaft (16), driven by the torque-controlled engine (17); the secondary
on the differential, its shaft speed an input (seed 002 sec. 2.2: "it is assumed that
omega_c2 is a measured external input"). The low-pressure side is held at ``p_l``.

Where this goes beyond the paper's text, it says so: the engine's inertia reflected onto
the primary shaft and its maximum-speed governor, a one-mass vehicle on the secondary (its speed an input when the
vehicle's mass is 0), a relief valve from the high to the low side, the make-up check valves
of a closed circuit (the high side never falls below the low side), an engine that cannot
be driven backwards. Layout: :mod:`hydraulics_sim.plants.drive_train.layout`. All SI.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hydraulics_sim.compiled import JIT
from hydraulics_sim.plants.ep_bench import model as unit
from hydraulics_sim.plants.drive_train.layout import (N_STATES, PRIMARY, SECONDARY, S, T, TRAIN_AT, U, UNIT_1,
                                                      UNIT_2)

INLINE = dict(JIT, inline="always")
Y_OMEGA_1, Y_P_H, Y_T_I, Y_OMEGA_2 = (S[n] for n in ("primary_shaft_speed", "high_pressure", "engine_torque",
                                                      "secondary_shaft_speed"))
Y_P_A1, Y_P_A2 = PRIMARY + unit.Y_CONTROL_PRESSURE, SECONDARY + unit.Y_CONTROL_PRESSURE
U_V_1, U_V_2, U_T_REQ, U_OMEGA_2, U_ENABLE = (U[n] for n in ("valve_voltage_1", "valve_voltage_2",
                                                               "engine_torque_request", "secondary_shaft_speed",
                                                               "enable"))
T_V_H, T_P_L, T_I0, T_TAU, T_J_E, T_CRACK, T_GRAD = (TRAIN_AT + T[n] for n in (
    "coupling_volume", "low_pressure", "gear_ratio", "engine_time_constant", "engine_inertia",
    "relief_crack_pressure", "relief_gradient"))
T_W_MAX, T_W_BAND = TRAIN_AT + T["engine_max_speed"], TRAIN_AT + T["engine_governor_band"]
T_M, T_R_W, T_I_D, T_C_R, T_CDA, T_RHO = (TRAIN_AT + T[n] for n in (
    "vehicle_mass", "wheel_radius", "axle_ratio", "rolling_resistance", "drag_area", "air_density"))
ROLLING_SIGN_SPEED = 0.05   # m/s: sign(v) of the rolling resistance regularised over it
G = 9.81
FLOOR_BAND = 0.5e5   # Pa: a falling pressure this close to its floor slows down (as ep_bench.cavitation_floor)

OUTPUTS = ("high_pressure", "swash_angle_1", "swash_angle_2", "control_pressure_1", "control_pressure_2",
           "coil_current_1", "coil_current_2", "primary_shaft_speed", "secondary_shaft_speed", "engine_torque",
           "primary_torque", "secondary_torque", "pump_flow_1", "pump_flow_2", "relief_flow",
           "displacement_ratio_1", "displacement_ratio_2", "engine_power", "secondary_power",
           "torque_loss_power", "flow_loss_power")
N_OUTPUTS = len(OUTPUTS)


@nb.njit(**JIT)
def floored_rate(value, rate, floor):
    """``rate`` of a pressure that must not fall below ``floor``: a falling one within
    FLOOR_BAND of it is slowed by the smoothstep of its distance (the right-hand side
    stays continuously differentiable), a rising one is not."""
    if rate < 0.0:
        z = (value - floor) / FLOOR_BAND
        if z < 1.0:
            z = max(z, 0.0)
            return rate * z * z * (3.0 - 2.0 * z)
    return rate


@nb.njit(**JIT)
def governor(speed, max_speed, band):
    """Share of the engine's torque its governor lets through at engine ``speed`` [rad/s]
    (beyond the paper: a torque-controlled engine still has its maximum-speed cut-off):
    1 up to ``max_speed - band``, falling linearly to 0 at ``max_speed``."""
    return min(max((max_speed - speed) / band, 0.0), 1.0)


@nb.njit(**JIT)
def shaft_torque(tan_phi, dp, omega, p):
    """Torque a unit's shaft takes [N*m]: ideal ``V_p dp / 2 pi`` (seed 002 (4b)) plus the
    torque loss polynomial (6), at the pressure difference ``dp`` across it. Negative: the
    unit drives its shaft (motor)."""
    return unit.displaced_volume(tan_phi, p) / (2.0 * math.pi) * dp + unit.torque_loss(dp, omega, p)


@nb.njit(**INLINE)
def _train(t, y, u, p, dy, out, with_outputs):
    p1 = p[UNIT_1:UNIT_2]
    p2 = p[UNIT_2:TRAIN_AT]
    enabled = u[U_ENABLE] >= 0.5
    p_h = y[Y_P_H]
    p_l = p[T_P_L]
    dp = p_h - p_l
    omega_1 = y[Y_OMEGA_1]
    vehicle = p[T_M] > 0.0
    omega_2 = y[Y_OMEGA_2] if vehicle else u[U_OMEGA_2]
    i0 = p[T_I0]
    v_1 = u[U_V_1] if enabled else 0.0
    v_2 = u[U_V_2] if enabled else 0.0

    # the two units, the EP bench's equations; each valve is supplied from the high side
    om_s1, q_d1, tan_1, cos2_1, p_a1, dphi_1, dsv_1 = unit.unit_part(y, PRIMARY, dy, v_1, p_h, omega_1, p1)
    om_s2, q_d2, tan_2, cos2_2, p_a2, dphi_2, dsv_2 = unit.unit_part(y, SECONDARY, dy, v_2, p_h, omega_2, p2)
    dy[Y_P_A1] = floored_rate(y[Y_P_A1], dy[Y_P_A1], p1[unit.P_CAVITATION_PRESSURE])
    dy[Y_P_A2] = floored_rate(y[Y_P_A2], dy[Y_P_A2], p2[unit.P_CAVITATION_PRESSURE])

    # primary shaft (16), from (3c): D_c1 domega_c1/dt = i0 T_i - T_1 - dD_c1/dphi omega_s1 omega_c1,
    # D_c1 of (2b) plus the engine's inertia reflected through the gear (beyond the paper)
    k_p = p1[unit.P_PISTON_PITCH_RADIUS] ** 2 * p1[unit.P_PISTON_MASS] * p1[unit.P_N_PISTONS]
    d_c1 = p1[unit.P_BARREL_INERTIA] + 0.5 * k_p * (2.0 + tan_1 * tan_1) + i0 * i0 * p[T_J_E]
    dd_c1 = k_p * tan_1 / cos2_1
    torque_1 = shaft_torque(tan_1, dp, omega_1, p1)
    # (a negative T_i is the engine's drag, motored with the fuel off: the governor cuts fuel only)
    t_i = y[Y_T_I]
    engine = i0 * (t_i * governor(i0 * omega_1, p[T_W_MAX], p[T_W_BAND]) if t_i > 0.0 else t_i)
    domega = (engine - torque_1 - dd_c1 * om_s1 * omega_1) / d_c1
    if omega_1 <= 0.0 and domega < 0.0:
        domega = 0.0   # the engine is not driven backwards (it stalls)
    dy[Y_OMEGA_1] = domega

    # torque-controlled engine (17): dT_i/dt = a_i (hat T_i - T_i)
    request = u[U_T_REQ] if enabled else 0.0
    dy[Y_T_I] = (request - y[Y_T_I]) / p[T_TAU]

    # the units' flows into the high side (9) at the pressure difference across them;
    # the coupling volume (18): dp_h/dt = beta / V_h (q_p1 + q_p2), less the relief flow
    q_p1 = unit.pump_flow(tan_1, om_s1, dp, omega_1, q_d1, cos2_1, p1)
    q_p2 = unit.pump_flow(tan_2, om_s2, dp, omega_2, q_d2, cos2_2, p2)
    q_relief = p[T_GRAD] * max(p_h - p[T_CRACK], 0.0)
    q_net = q_p1 + q_p2 - q_relief
    rate = unit.volume_stiffness(p_h, q_net, p1) / p[T_V_H] * q_net
    dy[Y_P_H] = floored_rate(p_h, rate, p_l)   # make-up check valves from the low side

    # the vehicle (beyond the paper): one mass through the differential, rolling and air
    # resistance, J_v domega_c2/dt = -T_2 - (r_w / i_d) (F_roll + F_air), J_v = m (r_w / i_d)^2;
    # at rest it does not roll backwards (flat road)
    torque_2 = shaft_torque(tan_2, dp, omega_2, p2)
    if vehicle:
        lever = p[T_R_W] / p[T_I_D]
        v = omega_2 * lever
        resistance = (p[T_C_R] * p[T_M] * G * math.tanh(v / ROLLING_SIGN_SPEED)
                      + 0.5 * p[T_RHO] * p[T_CDA] * v * abs(v))
        accel = (-torque_2 - lever * resistance) / (p[T_M] * lever * lever)
        if omega_2 <= 0.0 and accel < 0.0:
            accel = 0.0
        dy[Y_OMEGA_2] = accel
    else:
        dy[Y_OMEGA_2] = 0.0   # (the input's speed)

    if with_outputs:
        out[0] = p_h
        out[1] = y[PRIMARY + unit.Y_SWASH_ANGLE]
        out[2] = y[SECONDARY + unit.Y_SWASH_ANGLE]
        out[3] = p_a1
        out[4] = p_a2
        out[5] = y[PRIMARY + unit.Y_COIL_CURRENT]
        out[6] = y[SECONDARY + unit.Y_COIL_CURRENT]
        out[7] = omega_1
        out[8] = omega_2
        out[9] = y[Y_T_I]
        out[10] = torque_1
        out[11] = torque_2
        out[12] = q_p1
        out[13] = q_p2
        out[14] = q_relief
        out[15] = tan_1 / p1[unit.P_TAN_SWASH_MAX_ANGLE]
        out[16] = tan_2 / p2[unit.P_TAN_SWASH_MAX_ANGLE]
        out[17] = engine * omega_1                                  # engine power at the primary shaft [W]
        out[18] = torque_2 * omega_2                                # the secondary shaft's input [W] (< 0: it drives)
        out[19] = (unit.torque_loss(dp, omega_1, p1) * omega_1      # torque loss (6) [W]
                   + unit.torque_loss(dp, omega_2, p2) * omega_2)
        out[20] = dp * (unit.pump_leakage(dp, omega_1, p1) + unit.pump_leakage(dp, omega_2, p2)
                        + q_d1 + q_d2 + q_relief)                   # flows lost to the low side, (9), (10) [W]


@nb.njit(**JIT)
def rhs(t, y, u, p, dy):
    """dy/dt of the drive train, in place. ``t`` [s], ``y``/``u``/``p`` per layout.py."""
    _train(t, y, u, p, dy, dy, False)


@nb.njit(**JIT)
def outputs(y, u, p, out, scratch):
    """The drive train's quantities in the order of :data:`OUTPUTS` (SI units) into
    ``out``; ``scratch``: N_STATES floats."""
    _train(0.0, y, u, p, scratch, out, True)


STOP_PAIRS = np.array([[PRIMARY + unit.Y_SWASH_ANGLE, PRIMARY + unit.Y_SWASH_RATE],
                       [PRIMARY + unit.Y_SPOOL_POSITION, PRIMARY + unit.Y_SPOOL_VELOCITY],
                       [SECONDARY + unit.Y_SWASH_ANGLE, SECONDARY + unit.Y_SWASH_RATE],
                       [SECONDARY + unit.Y_SPOOL_POSITION, SECONDARY + unit.Y_SPOOL_VELOCITY]], dtype=np.int64)


@nb.njit(**JIT)
def stop_bounds(p, k):
    """(lower, upper) stop of pair ``STOP_PAIRS[k]`` [rad or m] (seed 002 Remark 1)."""
    base = UNIT_1 if k < 2 else UNIT_2
    if k % 2 == 0:
        return p[base + unit.P_SWASH_MIN_ANGLE], p[base + unit.P_SWASH_MAX_ANGLE]
    return -p[base + unit.P_SPOOL_MAX_STROKE], p[base + unit.P_SPOOL_MAX_STROKE]


@nb.njit(**JIT)
def held_on_stop(y, dy, p, k):
    """True if stop pair ``STOP_PAIRS[k]`` sits on one of its stops and the unit's
    ``stop()`` holds it there (its position and velocity rates exactly 0)."""
    i_x = STOP_PAIRS[k, 0]
    if dy[i_x] != 0.0 or dy[STOP_PAIRS[k, 1]] != 0.0:
        return False
    lo, hi = stop_bounds(p, k)
    return y[i_x] >= hi or y[i_x] <= lo


@nb.njit(**JIT)
def project(y, p):
    """After a step: the plates and spools onto their stops (velocity into a stop
    removed), the high side not below the low side, the engine not backwards."""
    for k in range(STOP_PAIRS.shape[0]):
        lo, hi = stop_bounds(p, k)
        i_x, i_v = STOP_PAIRS[k, 0], STOP_PAIRS[k, 1]
        if y[i_x] > hi:
            y[i_x] = hi
            y[i_v] = min(y[i_v], 0.0)
        elif y[i_x] < lo:
            y[i_x] = lo
            y[i_v] = max(y[i_v], 0.0)
    y[Y_P_H] = max(y[Y_P_H], p[T_P_L])
    y[Y_OMEGA_1] = max(y[Y_OMEGA_1], 0.0)
    y[Y_OMEGA_2] = max(y[Y_OMEGA_2], 0.0)


STATE_SCALE = np.array([0.3, 100.0, 1.0e7, 1.0, 1.0e-3, 10.0] * 2 + [100.0, 1.0e7, 100.0, 100.0])
assert STATE_SCALE.size == N_STATES


@nb.njit(**JIT)
def jacobian(t, y, u, p, f0, jac, ytmp, ftmp):
    """Forward-difference Jacobian at ``f0 = rhs(y)``, one column per rhs call."""
    n = y.shape[0]
    for j in range(n):
        h = 1.5e-8 * max(abs(y[j]), STATE_SCALE[j])
        for k in range(n):
            ytmp[k] = y[k]
        ytmp[j] += h
        rhs(t, ytmp, u, p, ftmp)
        for k in range(n):
            jac[k, j] = (ftmp[k] - f0[k]) / h
