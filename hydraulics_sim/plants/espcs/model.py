"""The ESPCS of seed 001 (Yan et al., Processes 2022, 10, 786): a permanent-magnet
synchronous servo motor, speed-controlled by its drive, turns a fixed-displacement axial
piston pump whose two ports feed the two chambers of a single-rod cylinder through the
damping orifices 13.1/13.2 (Figure 3); an accumulator replenishes the low side through
the check valves 7.1/7.2, the relief valves 6.1/6.2 protect both sides, and the solenoid
valve 5.2 holds the rod side at the accumulator's pressure (pressure-control mode: the
cylinder's flow asymmetry goes to the accumulator). The cylinder presses on a spring load
(a press tool), so each chamber pressure holds a piston position.

States ``y`` (14): motor speed ``omega`` [rad/s], rotor angle ``theta`` [rad], d-q
currents ``i_d, i_q`` [A], the drive's speed-PI integral [A] and current-PI integrals
[V], pressures [Pa] of pump port A, cylinder chamber 1 (rodless), chamber 2 (rod side),
pump port B and the low side L (accumulator), piston position ``x`` [m] and velocity
``v`` [m/s]. Inputs per step: speed set point [rad/s], enable [1].

Equations (seed 001 section and number; SI units):
- PMSM, sec. 3.1: flux ``psi_d = L_d i_d + psi_f, psi_q = L_q i_q`` (1); voltages
  ``U_d = R i_d + dpsi_d/dt - w_e psi_q``, ``U_q = R i_q + dpsi_q/dt + w_e psi_d`` (2)
  [V]; torque ``T_e = 3/2 n_p (psi_f i_q + (L_d - L_q) i_d i_q)`` (3) [N m]; motion
  ``T_e - T_L = J dw/dt + D w`` (4). ``w_e = n_p w``.
- The servo drive (not in the seed; a standard field-oriented drive): a speed PI at the
  bench file's bandwidth gives ``i_q*`` within the current limit (``i_d* = 0``), a current
  PI per axis with back-EMF decoupling gives the voltages within the voltage limit; both
  run at the substep rate (8 kHz, a servo drive's PWM rate). Disabled: the inverter is off
  (safe torque off), no current flows.
- Pump, sec. 3.2: ideal flow ``D_p w / (2 pi)`` [m^3/s] from port B to A, less the
  leakage of the three gaps (slipper (13), piston (14), port plate (15), summed as
  ``C_l`` by :mod:`.bench` from the bench file's gap geometry) from each port to the
  case, which drains to the low side; load torque ``T_L = D_p (p_A - p_B) / (2 pi)``.
- Accumulator, sec. 3.3, Eqs. (19)-(21): adiabatic gas ``p_g V_g^k = const`` [Pa abs,
  m^3]; the bladder's stiffness ``k_g = A^2 dP/dV`` (20) is the gas's own, and its
  damping ``C_g = 8 pi mu_g V_g / A`` (21) is ~1 Pa s/m^3 for nitrogen, negligible, so
  the gas follows the oil pressure quasi-statically: the low side's capacitance is
  ``V_L / beta + V_g / (k p_abs)`` while the gas is compressed (above its pre-charge).
- Cylinder, sec. 3.4, Eqs. (26)-(27): ``Q_1 = C_ip (p_1 - p_2) + C_ep p_1 + V_1/beta
  dp_1/dt + A_1 dx/dt``, ``Q_2 = C_ip (p_1 - p_2) - C_ep p_2 - V_2/beta dp_2/dt + A_2
  dx/dt`` with ``V_1 = V_10 + A_1 x``, ``V_2 = V_20 + A_2 (L - x)``.
- Orifices, sec. 3.5 Eq. (22): ``Q = C_d A sqrt(2 |dp| / rho) sign(dp)``, made laminar
  below ``p_tr`` as ``C_d A sqrt(2/rho) dp / (dp^2 + p_tr^2)^(1/4)`` (the flow at low
  Reynolds number; it keeps the conductance finite at zero pressure drop). Check and
  relief valves: linear in the pressure above their cracking pressure.
- Continuity, sec. 3.5 Eq. (23), per volume: ``C dp/dt = sum Q - dV/dt``.
- Piston, sec. 3.5 Eq. (25): ``m dv/dt = A_1 p_1 - A_2 p_2 - C v - K x - F_f`` with the
  load spring ``K`` and damping ``C`` [N/m, N s/m]; stiff end stops at 0 and the stroke.

Effects (each neutral at 0): the dead zone (28) and the flow envelope (29) of Appendix A
(:mod:`.maps`), the cylinder friction map (30)-(31), the servo speed fluctuation of
sec. 4.2.1, an accumulator pre-charge error and extra pump leakage (a worn pump).

Integration: fixed substeps (``substep_s``, 0.125 ms) per output step. The drive's
currents exactly (linear ODE, voltage held over the substep); the five pressures by
linearly implicit Euler, each element's flow linearised in its own pressure drop (so the
scheme keeps the oil, and an orifice, a valve or the laminar gaps stay stable at any
stiffness); the motor's speed and the piston's velocity semi-implicitly (the friction
map's slope implicit); the position with the new velocity (symplectic Euler).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hydraulics_sim.compiled import ALLOCATING, JIT
from hydraulics_sim.effect import Effect

# the bench file's nominal values (SI), in the parameter vector's order
NOMINAL = (
    "pole_pairs", "stator_resistance_ohm", "d_inductance_h", "q_inductance_h", "pm_flux_wb",
    "inertia_kg_m2", "motor_damping_n_m_s", "current_limit_a", "voltage_limit_v",
    "speed_loop_bandwidth_rad_s", "current_loop_bandwidth_rad_s", "max_speed_rad_s",
    "displacement_m3_per_rev", "pump_leakage_coefficient_m3_s_pa",
    "bulk_modulus_pa", "density_kg_m3", "port_volume_m3", "low_side_volume_m3",
    "orifice_area_m2", "discharge_coefficient", "laminar_transition_pa",
    "piston_area_m2", "annulus_area_m2", "stroke_m", "dead_volume_1_m3", "dead_volume_2_m3",
    "cylinder_internal_leakage_m3_s_pa", "cylinder_external_leakage_m3_s_pa",
    "moving_mass_kg", "load_stiffness_n_m", "load_damping_n_s_m",
    "check_crack_pa", "check_conductance_m3_s_pa", "relief_crack_pa", "relief_gradient_m3_s_pa",
    "solenoid_valve_area_m2", "gas_volume_m3", "precharge_pa", "polytropic_index", "substep_s",
)
EFFECT_PARAMETERS = ("dead_zone_scale", "envelope_scale", "friction_scale", "speed_fluctuation_load",
                     "speed_fluctuation_speed", "precharge_error_pa", "pump_leakage_increase")
PARAMETERS = NOMINAL + EFFECT_PARAMETERS
P = {name: i for i, name in enumerate(PARAMETERS)}
STATES = ("motor_speed", "rotor_angle", "d_current", "q_current", "speed_integral", "d_voltage_integral",
          "q_voltage_integral", "pump_pressure_a", "cylinder_pressure_1", "cylinder_pressure_2",
          "pump_pressure_b", "low_pressure", "cylinder_position", "cylinder_velocity")
INPUTS = ("motor_speed_setpoint", "enable")
# the sensors, in this order, then what only the model knows
OUTPUTS = ("motor_speed", "motor_current", "pump_pressure_a", "pump_pressure_b", "cylinder_pressure_1",
           "cylinder_pressure_2", "cylinder_position")
EXTRA = ("low_pressure", "cylinder_velocity", "pump_flow", "motor_torque")
ATMOSPHERE = 1.0e5     # [Pa]: gauge to absolute
# the compiled step reads the vector by position
assert (P["substep_s"], P["dead_zone_scale"], P["pump_leakage_increase"]) == (39, 40, 46)


class DeadZone(Effect):
    name = "pump_dead_zone"
    enters = "pump flow: the speed Appendix A's map (28) needs to hold a pressure, beyond the three laminar gaps"
    source = "seed 001 sec. 4.2.2, Eq. (28), Appendix A"
    parameters = {"dead_zone_scale": 0.0}


class FlowEnvelope(Effect):
    name = "flow_envelope"
    enters = "pump flow: the speed-dependent loss of the envelope map (29)"
    source = "seed 001 sec. 4.2.2, Eq. (29), Appendix A"
    parameters = {"envelope_scale": 0.0}


class CylinderFriction(Effect):
    name = "cylinder_friction"
    enters = "piston force balance: the friction map of (30)-(31)"
    source = "seed 001 sec. 4.2.4, Eqs. (30)-(31), Appendix A"
    parameters = {"friction_scale": 0.0}


class SpeedFluctuation(Effect):
    name = "speed_fluctuation"
    enters = "motor speed: a once-per-revolution fluctuation K_l |T_L| + K_a |w| the drive follows"
    source = "seed 001 sec. 4.2.1"
    parameters = {"speed_fluctuation_load": 0.0, "speed_fluctuation_speed": 0.0}


class PrechargeError(Effect):
    name = "precharge_error"
    enters = "accumulator: the gas pre-charge off the bench file's"
    source = "seed 001 sec. 3.3, Eq. (19)"
    parameters = {"precharge_error_pa": 0.0}


class PumpLeakage(Effect):
    name = "pump_leakage"
    enters = "pump flow: the three gaps' leakage C_l times 1 + x (a worn pump)"
    source = "seed 001 sec. 3.2, Eqs. (13)-(15)"
    parameters = {"pump_leakage_increase": 0.0}


EFFECTS: dict[str, type[Effect]] = {e.name: e for e in (DeadZone, FlowEnvelope, CylinderFriction, SpeedFluctuation,
                                                        PrechargeError, PumpLeakage)}


def parameter_vector(physics: dict[str, float], effects: dict[str, dict[str, float]] | None = None) -> np.ndarray:
    p = np.zeros(len(PARAMETERS))
    for name in NOMINAL:
        p[P[name]] = physics[name]
    for values in (effects or {}).values():
        for key, value in values.items():
            p[P[key]] = value
    return p


class Tables:
    """The maps the compiled step reads (:mod:`.maps`): the dead zone's hold speed over
    pressure, forward and reversed [Pa -> rad/s], and the friction map [m/s -> N]."""

    def __init__(self) -> None:
        from hydraulics_sim.plants.espcs import maps

        self.hold_p, self.hold_forward, self.hold_reverse = maps.hold_speed_table()
        self.friction_v, self.friction_f = maps.friction_table()


@nb.njit(**JIT)
def _orifice(dp, k, p_tr):
    """Q and dQ/d(dp) of the regularised orifice (module docstring)."""
    r = dp * dp + p_tr * p_tr
    q4 = math.sqrt(math.sqrt(r))
    q = k * dp / q4
    g = k * (0.5 * dp * dp + p_tr * p_tr) / (r * q4)
    return q, g


@nb.njit(**JIT)
def _table(x, xs, fs):
    """The piecewise-linear table ``(xs, fs)`` at ``x`` (held beyond its ends): value and
    slope of the segment ``x`` is in."""
    n = xs.shape[0]
    if x <= xs[0]:
        return fs[0], 0.0
    if x >= xs[n - 1]:
        return fs[n - 1], 0.0
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    slope = (fs[hi] - fs[lo]) / (xs[hi] - xs[lo])
    return fs[lo] + slope * (x - xs[lo]), slope


@nb.njit(**JIT)
def _uniform(x, x_end, fs):
    """The table ``fs`` on the uniform grid ``[0, x_end]`` at ``x >= 0``: value and slope."""
    n = fs.shape[0]
    u = x / x_end * (n - 1)
    if u >= n - 1:
        return fs[n - 1], 0.0
    i = int(u)
    slope = (fs[i + 1] - fs[i]) * (n - 1) / x_end
    return fs[i] + (u - i) * (fs[i + 1] - fs[i]), slope


@nb.njit(**JIT)
def _envelope_loss(dp, omega):
    """maps.envelope_loss for one point [m^3/s] (the cross terms of (29))."""
    x = min(max(dp / 1.0e5, 0.0), 250.0)
    n = min(abs(omega) * 60.0 / (2.0 * math.pi), 2000.0)
    cross = -5.464e-6 * x * n + 2.583e-9 * x * x * n + 7.639e-10 * x * n * n
    return max(-cross, 0.0) * 1.0e-3 / 60.0


@nb.njit(**JIT)
def substep(y, p, hold_p, hold_f, hold_r, fr_v, fr_f, setpoint, enable, h, k, fluctuation, out):
    """Advance ``y`` by ``h`` [s] (module docstring); ``k``: the step's constants
    (:func:`step`); ``fluctuation``: the speed fluctuation added to the drive's target over
    the step [rad/s]. ``out[9], out[10]`` get the pump's net flow into port A [m^3/s] and
    the motor torque [N m]."""
    decay_d, decay_q, kp_s, ki_s, k_o, k_sv = k
    n_p, R, L_d, L_q, psi_f = p[0], p[1], p[2], p[3], p[4]
    J, D_m, i_max, u_max = p[5], p[6], p[7], p[8]
    w_s, w_c, w_max = p[9], p[10], p[11]
    D = p[12] / (2.0 * math.pi)
    C_l = p[13] * (1.0 + p[46])
    beta, rho = p[14], p[15]
    omega = y[0]
    p_a, p_1, p_2, p_b, p_l = y[7], y[8], y[9], y[10], y[11]
    x, v = y[12], y[13]
    torque_load = D * (p_a - p_b)

    # --- the servo drive and the motor (sec. 3.1, Eqs. (1)-(4)) ---
    w_e = n_p * omega
    if enable < 0.5:
        y[2] = 0.0
        y[3] = 0.0
        y[4] = 0.0
        y[5] = 0.0
        y[6] = 0.0
    else:
        target = min(max(setpoint, -w_max), w_max)
        target += fluctuation
        e = target - omega
        i_ref = kp_s * e + ki_s * y[4]
        if (i_ref < i_max or e < 0.0) and (i_ref > -i_max or e > 0.0):
            y[4] += e * h
        i_ref = min(max(kp_s * e + ki_s * y[4], -i_max), i_max)
        # current PIs with back-EMF decoupling, per axis (i_d* = 0)
        e_d, e_q = -y[2], i_ref - y[3]
        u_d = L_d * w_c * e_d + R * w_c * y[5] - w_e * L_q * y[3]
        u_q = L_q * w_c * e_q + R * w_c * y[6] + w_e * (L_d * y[2] + psi_f)
        mag = math.sqrt(u_d * u_d + u_q * u_q)
        if mag > u_max:
            u_d *= u_max / mag
            u_q *= u_max / mag
        else:
            y[5] += e_d * h
            y[6] += e_q * h
        # Eq. (2) for each axis, linear in its current over the substep: exact
        i_d, i_q = y[2], y[3]
        ss_d = (u_d + w_e * L_q * i_q) / R
        ss_q = (u_q - w_e * (L_d * i_d + psi_f)) / R
        y[2] = ss_d + (i_d - ss_d) * decay_d
        y[3] = ss_q + (i_q - ss_q) * decay_q
    torque = 1.5 * n_p * (psi_f * y[3] + (L_d - L_q) * y[2] * y[3])       # Eq. (3)
    omega = (omega + h * (torque - torque_load) / J) / (1.0 + h * D_m / J)   # Eq. (4)
    y[0] = omega
    y[1] = (y[1] + h * omega) % (2.0 * math.pi)

    # --- flows (sec. 3.2, 3.5) at the substep's start pressures ---
    p_tr = p[20]
    q_o1, g_o1 = _orifice(p_a - p_1, k_o, p_tr)           # 13.1: port A -> chamber 1
    q_o2, g_o2 = _orifice(p_2 - p_b, k_o, p_tr)           # 13.2: chamber 2 -> port B
    q_sv, g_sv = _orifice(p_b - p_l, k_sv, p_tr)   # 5.2: B -> L
    q_pump = D * omega
    dp_ab = p_a - p_b
    loss = 0.0
    g_loss = 0.0
    if p[40] != 0.0:      # dead zone (28): the hold speed beyond the laminar gaps'
        q_dz, g_dz = 0.0, 0.0
        mag = abs(dp_ab)
        if mag > 0.0:
            top = hold_p[hold_p.shape[0] - 1]
            if dp_ab > 0.0:
                w_hold, slope = _uniform(mag, top, hold_f)
            else:
                w_hold, slope = _uniform(mag, top, hold_r)
                w_hold, slope = -w_hold, -slope
            extra = D * w_hold - p[13] * mag
            if extra > 0.0:
                q_dz = p[40] * extra
                g_dz = p[40] * max(D * slope - p[13], 0.0)
        loss += math.copysign(q_dz, dp_ab)
        g_loss += g_dz
    if p[41] != 0.0 and omega * dp_ab > 0.0:   # envelope (29): pumping against the pressure
        loss += math.copysign(p[41] * _envelope_loss(abs(dp_ab), omega), dp_ab)
    leak_a, leak_b = C_l * (p_a - p_l), C_l * (p_b - p_l)
    q_net = q_pump - loss                                 # B -> A through the rotating group
    cv_a = p[32] * max(p_l - p_a - p[31], 0.0)            # 7.1: L -> A
    cv_b = p[32] * max(p_l - p_b - p[31], 0.0)            # 7.2: L -> B
    g_cv_a = p[32] if p_l - p_a - p[31] > 0.0 else 0.0
    g_cv_b = p[32] if p_l - p_b - p[31] > 0.0 else 0.0
    rv_a = p[34] * max(p_a - p_l - p[33], 0.0)            # 6.1: A -> L
    rv_b = p[34] * max(p_b - p_l - p[33], 0.0)            # 6.2: B -> L
    g_rv_a = p[34] if p_a - p_l - p[33] > 0.0 else 0.0
    g_rv_b = p[34] if p_b - p_l - p[33] > 0.0 else 0.0
    C_ip, C_ep = p[26], p[27]
    q_int = C_ip * (p_1 - p_2)
    a_1, a_2, stroke = p[21], p[22], p[23]
    V_1 = p[24] + a_1 * x
    V_2 = p[25] + a_2 * (stroke - x)
    V_port = p[16]
    # --- pressures (Eq. (23)): linearly implicit Euler over the five volumes, every
    # element's flow linearised in its own pressure drop, so that what one volume loses
    # the next one gains (the scheme keeps the oil) and a stiff orifice stays stable.
    # (C/h + G) dp = Q, G the elements' conductances; solved by eliminating chamber 1,
    # chamber 2 and the low side, then the 2 x 2 system of the two pump ports.
    c_l = p[17] / beta
    p_abs = p_l + ATMOSPHERE
    p0_abs = p[37] + p[45] + ATMOSPHERE
    if p_abs > p0_abs:          # the gas while compressed (Eqs. (19)-(21))
        kappa = p[38]
        c_l += p[36] * (p0_abs / p_abs) ** (1.0 / kappa) / (kappa * p_abs)
    g_ab = g_loss
    g_al = C_l + g_cv_a + g_rv_a
    g_bl = C_l + g_sv + g_cv_b + g_rv_b
    q_a = q_net - leak_a - q_o1 + cv_a - rv_a
    q_1 = q_o1 - q_int - C_ep * p_1 - a_1 * v
    q_2 = q_int - C_ep * p_2 - q_o2 + a_2 * v
    q_b = q_o2 - q_net - leak_b - q_sv + cv_b - rv_b
    q_low = leak_a + leak_b + q_sv - cv_a - cv_b + rv_a + rv_b
    bh = 1.0 / (beta * h)
    m_a = V_port * bh + g_o1 + g_ab + g_al
    m_1 = V_1 * bh + g_o1 + C_ip + C_ep
    m_2 = V_2 * bh + C_ip + g_o2 + C_ep
    m_b = V_port * bh + g_o2 + g_ab + g_bl
    m_l = c_l / h + g_al + g_bl
    # chamber 1: d1 = (q_1 + g_o1 dA + C_ip d2) / m_1; into chamber 2's row:
    i_1, i_l = 1.0 / m_1, 1.0 / m_l
    i_2 = 1.0 / (m_2 - C_ip * C_ip * i_1)
    a2_0 = (q_2 + C_ip * q_1 * i_1) * i_2             # d2 = a2_0 + a2_a dA + a2_b dB
    a2_a = C_ip * g_o1 * i_1 * i_2
    a2_b = g_o2 * i_2
    a1_0 = (q_1 + C_ip * a2_0) * i_1                  # d1 = a1_0 + a1_a dA + a1_b dB
    a1_a = (g_o1 + C_ip * a2_a) * i_1
    a1_b = C_ip * a2_b * i_1
    # low side: dL = (q_low + g_al dA + g_bl dB) / m_l
    # port A: m_a dA - g_o1 d1 - g_ab dB - g_al dL = q_a; port B likewise
    k_aa = m_a - g_o1 * a1_a - g_al * g_al * i_l
    k_ab = -g_ab - g_o1 * a1_b - g_al * g_bl * i_l
    r_a = q_a + g_o1 * a1_0 + g_al * q_low * i_l
    k_ba = -g_ab - g_o2 * a2_a - g_bl * g_al * i_l
    k_bb = m_b - g_o2 * a2_b - g_bl * g_bl * i_l
    r_b = q_b + g_o2 * a2_0 + g_bl * q_low * i_l
    i_det = 1.0 / (k_aa * k_bb - k_ab * k_ba)
    d_a = (r_a * k_bb - k_ab * r_b) * i_det
    d_b = (k_aa * r_b - k_ba * r_a) * i_det
    y[7] = p_a + d_a
    y[8] = p_1 + a1_0 + a1_a * d_a + a1_b * d_b
    y[9] = p_2 + a2_0 + a2_a * d_a + a2_b * d_b
    y[10] = p_b + d_b
    y[11] = p_l + (q_low + g_al * d_a + g_bl * d_b) * i_l

    # --- the piston (Eq. (25)) with the new pressures ---
    m, K, C = p[28], p[29], p[30]
    force = a_1 * y[8] - a_2 * y[9] - K * x - C * v
    damping = C
    if p[42] != 0.0:
        f, slope = _table(v, fr_v, fr_f)
        force += p[42] * f
        # the map's own slope at v, implicit with the damping (the ramp through zero is steep)
        damping += max(-p[42] * slope, 0.0)
    k_stop = 1.0e8
    if x < 0.0:
        force -= k_stop * x + 2.0e4 * v
        damping += 2.0e4
    elif x > stroke:
        force -= k_stop * (x - stroke) + 2.0e4 * v
        damping += 2.0e4
    v = v + h * force / (m + h * damping)
    y[13] = v
    y[12] = x + h * v
    out[9] = q_net - leak_a
    out[10] = torque


@nb.njit(**JIT)
def step(y, p, hold_p, hold_f, hold_r, fr_v, fr_f, setpoint, enable, dt, out):
    """Advance ``y`` by one output step ``dt`` in ``round(dt / substep_s)`` equal substeps;
    ``out`` (11,) gets OUTPUTS then EXTRA at the step's end."""
    # (rounded: a recording whose median period is 1.00001 ms must not get an 11th substep,
    # which would change the drive's discrete control loops)
    n = max(int(round(dt / p[39])), 1)
    h = dt / n
    # the constants of every substep: the currents' decay exp(-R h / L) per axis, the drive's
    # speed-PI gains (its bandwidth on the rotor's inertia: kp = J w_s / k_t, the PI's zero
    # at a quarter of it), the orifices' C_d A sqrt(2 / rho)
    kp_s = p[5] * p[9] / (1.5 * p[0] * p[4])
    root = math.sqrt(2.0 / p[15])
    k = (math.exp(-p[1] * h / p[2]), math.exp(-p[1] * h / p[3]), kp_s, kp_s * p[9] / 4.0,
         p[19] * p[18] * root, p[19] * p[35] * root)
    # the servo speed fluctuation (sec. 4.2.1), K_l |T_L| + K_a |w| once per revolution, at
    # the step's start and held over it: once per revolution is at most 50 Hz (3000 rpm)
    fluctuation = 0.0
    if p[43] != 0.0 or p[44] != 0.0:
        torque_load = p[12] / (2.0 * math.pi) * (y[7] - y[10])
        fluctuation = (p[43] * abs(torque_load) + p[44] * abs(y[0])) * math.sin(y[1])
    for _ in range(n):
        substep(y, p, hold_p, hold_f, hold_r, fr_v, fr_f, setpoint, enable, h, k, fluctuation, out)
    out[0] = y[0]
    out[1] = y[3]
    out[2] = y[7]
    out[3] = y[10]
    out[4] = y[8]
    out[5] = y[9]
    out[6] = y[12]
    out[7] = y[11]
    out[8] = y[13]


@nb.njit(**ALLOCATING)
def simulate_batch(y0, inputs, params, hold_p, hold_f, hold_r, fr_v, fr_f, dt, out):
    """Replays: ``y0`` (B, 14), ``inputs`` (T, 2), ``params`` (B, P); ``out`` (B, T, 11)."""
    y = np.empty(y0.shape[1])
    o = np.empty(out.shape[2])
    for b in range(params.shape[0]):
        y[:] = y0[b]
        for t in range(inputs.shape[0]):
            step(y, params[b], hold_p, hold_f, hold_r, fr_v, fr_f, inputs[t, 0], inputs[t, 1], dt, o)
            out[b, t, :] = o


def equilibrium_state(p: np.ndarray, pressure: float) -> np.ndarray:
    """At rest, every volume at ``pressure`` [Pa] and the piston where the spring balances
    it: ``K x = (A_1 - A_2) p`` (Eq. (25) at rest)."""
    y = np.zeros(len(STATES))
    y[7:12] = pressure
    y[12] = min(max((p[P["piston_area_m2"]] - p[P["annulus_area_m2"]]) * pressure / p[P["load_stiffness_n_m"]],
                    0.0), p[P["stroke_m"]])
    return y
