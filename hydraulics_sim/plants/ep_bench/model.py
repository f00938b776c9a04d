"""Right-hand side of the EP axial piston pump bench, ``rhs(t, y, u, p, dy)``.

The unit is the self-supplied, electro-proportional (EP) variable-displacement
axial piston unit of seed 002 (Zeman, Kemmetmueller, Kugi, IFAC-PapersOnLine
48-1, 2015), mounted on a bench: a speed-controlled drive turns it, it feeds a
line volume loaded by a proportional throttle valve and a relief valve (the
rig of seed 000, SAE 2011-01-2278) and, through a 4/3 directional valve, a
double-acting cylinder with a mass load (seed 001, Processes 2022, 10, 786,
sec. 3.4).

Layout of ``y``, ``u`` and ``p``: :mod:`hydraulics_sim.plants.ep_bench.layout`. All SI.
``p[model_reduced] = 1`` selects the reduced-order model of seed 002 sec. 3;
its fast states (swash rate, control pressure, spool velocity) then have zero
derivative here and are given algebraically by :func:`outputs`.

Where the extracted seed text is garbled, the equation was rebuilt from the
physics; each such place says so. The two-edge valve (``valve_flows``) is a
generalisation of seed 002 (8), (10), (13) to a 3/3 closed-centre valve whose
both metering edges leak slightly in the dead band (seed 002 Fig. 4); outside
the dead band it reduces to (8).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hydraulics_sim.plants.ep_bench.layout import INPUTS, PARAMETERS, STATES

for _i, (_name, _unit) in enumerate(STATES):
    globals()[f"Y_{_name.upper()}"] = _i
for _i, _name in enumerate(INPUTS):
    globals()[f"U_{_name.upper()}"] = _i
for _i, (_name, _unit) in enumerate(PARAMETERS):
    globals()[f"P_{_name.upper()}"] = _i

# numba options (hydraulics_sim.compiled): the model and the solver's kernels allocate
# nothing and compile with JIT, allocating code (solver._run and the like) with ALLOCATING
from hydraulics_sim.compiled import ALLOCATING, JIT  # noqa: E402
INLINE = dict(JIT, inline="always")  # compiled into each caller (a constant flag folds away)


@nb.njit(**JIT)
def derive(p):
    """Fill the DERIVED slots of ``p`` (layout.DERIVED) in place from its physics: the
    right-hand side reads them instead of evaluating ``tan(phi_hat)`` (seed 002 (5)),
    ``2 alpha_v cos(phi_jet)`` (13) and ``sqrt(2 / rho)`` (8) at every call, with the
    same operations in the same order (bit-identical results). Measured: rhs of the
    configured detailed model 189 -> 153 ns, reduced 154 -> 135 ns. Bench.parameter_vector
    and every solver run (solver._run, on its own copy) call it."""
    p[P_TAN_RESTORING_SPRING_NEUTRAL_ANGLE] = math.tan(p[P_RESTORING_SPRING_NEUTRAL_ANGLE])
    p[P_JET_FORCE_COEFFICIENT] = 2.0 * p[P_VALVE_DISCHARGE_COEFFICIENT] * math.cos(p[P_JET_ANGLE])
    p[P_ORIFICE_COEFFICIENT] = math.sqrt(2.0 / p[P_DENSITY])
    p[P_AIR_INVERSE_POLYTROPIC_INDEX] = 1.0 / p[P_AIR_POLYTROPIC_INDEX]
    p[P_TAN_SWASH_MAX_ANGLE] = math.tan(p[P_SWASH_MAX_ANGLE])


@nb.njit(**JIT)
def signed_sqrt(dp, p_t):
    """Turbulent orifice law ``sign(dp) sqrt(|dp|)`` [Pa^0.5], made smooth below the
    transition pressure ``p_t`` (laminar near zero: slope ``1/sqrt(p_t)``), so that
    the Jacobian stays finite at equal pressures. Equals sqrt(|dp|) to 0.1 % for
    ``|dp| > 30 p_t``."""
    return dp / math.sqrt(math.sqrt(dp * dp + p_t * p_t))


@nb.njit(**JIT)
def ramp(x, width):
    """Smooth max(x, 0) [same unit as x]: the slight shaping of the valve's opening
    area near the dead band, seed 002 Fig. 4 (``width`` -> 0 gives the ideal edge)."""
    if width <= 0.0:
        return max(x, 0.0)
    z = x / width
    if z > 30.0:
        return x
    if z < -40.0:  # width * log1p(exp(z)) < 5e-18 width: below a double's resolution of the sums it enters
        return 0.0
    return width * math.log1p(math.exp(z))


@nb.njit(**JIT)
def shaft_speed(y, p):
    """Pump shaft speed [rad/s]: the drive's mean speed state times the speed ripple
    ``1 + a sin(k theta_c)`` of order k per revolution (drive_speed_ripple; a = 0: off)."""
    a = p[P_SPEED_RIPPLE_AMPLITUDE]
    if a == 0.0:
        return y[Y_DRIVE_SPEED]
    return y[Y_DRIVE_SPEED] * (1.0 + a * math.sin(p[P_SPEED_RIPPLE_ORDER] * y[Y_SHAFT_ANGLE]))


@nb.njit(**JIT)
def effective_bulk_modulus(pressure, p):
    """Bulk modulus of oil with entrained air [Pa] (the usual isothermal/polytropic
    mixture law, e.g. Merritt, Hydraulic Control Systems, sec. 2.5): with air volume
    fraction x at atmospheric pressure p0 and polytropic index n,
    ``beta_e = beta (1 + x (p0/p)^(1/n)) / (1 + x (p0/p)^(1/n) beta / (n p))``.
    Neutral: ``air_fraction = 0`` gives ``beta``."""
    beta = p[P_BULK_MODULUS]
    x = p[P_AIR_FRACTION]
    if x <= 0.0:
        return beta
    inv_n = p[P_AIR_INVERSE_POLYTROPIC_INDEX]  # 1 / n (derive)
    p_abs = max(pressure + 1.0e5, 1.0e4)  # absolute pressure [Pa]
    # (p0/p)^(1/n) as exp(-log(p/p0)/n): ~10 ns less than pow per call, 4 calls per rhs
    # (1e-15 relative difference); the law multiplied through by p: one division
    r = x * math.exp(-inv_n * math.log(1.0e-5 * p_abs))
    return beta * (1.0 + r) * p_abs / (p_abs + r * beta * inv_n)


@nb.njit(**JIT)
def volume_stiffness(pressure, net_inflow, p):
    """:func:`effective_bulk_modulus` of an oil volume whose pressure rate is
    ``beta_e / V * net_inflow`` [Pa]; where the net inflow is exactly 0 (an idle
    cylinder's chambers: valve closed, rod at rest) the rate is 0 whatever the modulus,
    and the entrained-air law (an exp and a log) is not evaluated (``beta`` instead: the
    same rate, bit for bit)."""
    if net_inflow == 0.0:
        return p[P_BULK_MODULUS]
    return effective_bulk_modulus(pressure, p)


@nb.njit(**INLINE)
def valve_flows(s_v, p_h, p_a, p):
    """Control valve flow into the pushing cylinder and its jet force.

    Returns ``(q_a, q_d, f_jet)``: net flow into the pushing chamber [m^3/s], flow
    taken from the supply (seed 002 (10)) [m^3/s], and flow force on the spool
    (seed 002 (13)) [N]. Edge areas: ``A_P = A_leak + w ramp(s_v - gamma)``,
    ``A_T = A_leak + w ramp(-s_v - gamma)`` with overlap gamma (seed 002 Fig. 4).
    Edge flows: seed 002 (8) ``alpha_v A sqrt(2 dp / rho)``.
    """
    gamma = p[P_VALVE_OVERLAP]
    width = 0.05 * gamma
    w = p[P_VALVE_AREA_GRADIENT]
    area_p = p[P_VALVE_LEAK_AREA] + w * ramp(s_v - gamma, width)
    area_t = p[P_VALVE_LEAK_AREA] + w * ramp(-s_v - gamma, width)
    k = p[P_VALVE_DISCHARGE_COEFFICIENT] * p[P_ORIFICE_COEFFICIENT]
    p_t = p[P_ORIFICE_TRANSITION_PRESSURE]
    q_d = k * area_p * signed_sqrt(p_h - p_a, p_t)
    q_t = k * area_t * signed_sqrt(p_a - p[P_TANK_PRESSURE], p_t)
    # (13): F = 2 alpha_v cos(phi_jet) A dp, on both edges, scaled by the flow_forces effect
    c = p[P_JET_FORCE_COEFFICIENT] * p[P_FLOW_FORCE_FACTOR]
    f_jet = c * (area_p * (p_h - p_a) - area_t * (p_a - p[P_TANK_PRESSURE]))
    return q_d - q_t, q_d, f_jet


@nb.njit(**JIT)
def displaced_volume(tan_phi, p):
    """Geometric displacement ``V_p = 2 n_p r_p A_p tan(phi_s)`` [m^3/rev], seed 002 after (4b).
    (The helpers take tan, sin, cos of the swash angle from the caller: swash_trig() once
    per rhs/outputs call.)"""
    return 2.0 * p[P_N_PISTONS] * p[P_PISTON_PITCH_RADIUS] * p[P_PISTON_AREA] * tan_phi


@nb.njit(**JIT)
def swash_trig(phi):
    """``(cos, sin, tan, cos^2)`` of the swash angle, evaluated once per call of rhs/outputs."""
    c = math.cos(phi)
    s = math.sin(phi)
    return c, s, s / c, c * c


@nb.njit(**JIT)
def restoring_force(phi, tan_phi, p):
    """Restoring spring with pre-tension, seed 002 (5) [N]."""
    phi_hat = p[P_RESTORING_SPRING_NEUTRAL_ANGLE]
    return (p[P_RESTORING_SPRING_RATE] * p[P_ACTUATOR_RADIUS] * (tan_phi - p[P_TAN_RESTORING_SPRING_NEUTRAL_ANGLE])
            + p[P_RESTORING_SPRING_PRETENSION] * math.tanh(p[P_RESTORING_SPRING_SHARPNESS] * (phi - phi_hat)))


@nb.njit(**JIT)
def stationary_control_pressure(phi, tan_phi, p_h, p):
    """Explicit stationary pushing-cylinder pressure, seed 002 (25) [Pa]:
    ``p_a = (A_2 p_h + F_fs - T_s / r_a) / A_1``, swivel torque ``T_s = c_s p_h``."""
    t_s = p[P_SWIVEL_TORQUE_COEFFICIENT] * p_h
    p_a = (p[P_PULLING_AREA] * p_h + restoring_force(phi, tan_phi, p) - t_s / p[P_ACTUATOR_RADIUS]) / p[P_PUSHING_AREA]
    # limited to the pressures the valve can connect (tank .. supply)
    return min(max(p_a, p[P_TANK_PRESSURE]), max(p_h, p[P_TANK_PRESSURE]))


@nb.njit(**JIT)
def spool_forces(s_v, w_v, i, sin_phi, f_jet, p, with_friction):
    """Net spool force without inertia [N], seed 002 (12b): ``-c0 s_v - F_d - F_fb - F_jet + F_m(i)``,
    with F_d the Stribeck-type friction (12b), F_fb the feedback spring (14) and
    F_m = k_m i (linear magnet; seed 002 fits F_m from the EP map (15))."""
    c0 = p[P_CENTERING_SPRING_RATE] + p[P_FEEDBACK_SPRING_RATE]
    f_fb = p[P_FEEDBACK_SPRING_RATE] * p[P_FEEDBACK_RADIUS] * sin_phi + p[P_FEEDBACK_OFFSET_FORCE]
    f_d = p[P_SPOOL_VISCOUS_DAMPING] * w_v
    if with_friction and spool_friction_on(p):
        k_h = p[P_SPOOL_STATIC_FRICTION]
        k_c = p[P_SPOOL_COULOMB_FRICTION]
        # sign(w_v) regularised over spool_friction_velocity (Karnopp-free smooth form). The
        # Stribeck curve exp(-(c w^2)^(delta/2)): delta = 2 is seed 002's Gaussian (12b); a rig may
        # show another exponent (Armstrong-Helouvry 1994 reports 0.5 .. 2; 1 is Tustin's law)
        x = p[P_SPOOL_STRIBECK_COEFFICIENT] * w_v * w_v
        delta = p[P_SPOOL_STRIBECK_EXPONENT]
        if delta != 2.0:
            x = x ** (0.5 * delta)
        f_d += (k_c + (k_h - k_c) * math.exp(-x)) * math.tanh(w_v / p[P_SPOOL_FRICTION_VELOCITY])
    return -c0 * s_v - f_d - f_fb - f_jet + p[P_MAGNET_FORCE_GAIN] * i


@nb.njit(**JIT)
def stop(x, v, a, lo, hi):
    """Limit stops as in seed 002 Remark 1: at a stop, position and velocity are held
    while the acceleration pushes into it. Returns ``(dx, dv)``."""
    if x >= hi and a >= 0.0 and v >= 0.0:
        return 0.0, 0.0
    if x <= lo and a <= 0.0 and v <= 0.0:
        return 0.0, 0.0
    return v, a


@nb.njit(**JIT)
def directional_valve_flows(u_dir, p_h, p_1, p_2, p):
    """4/3 proportional directional valve, closed centre: P->A and B->T for u > 0,
    P->B and A->T for u < 0, orifice law seed 000 (2). Returns (q_from_line, q_1, q_2) [m^3/s]."""
    k = p[P_LOAD_VALVE_DISCHARGE_COEFFICIENT] * p[P_DIRECTIONAL_VALVE_AREA] * p[P_ORIFICE_COEFFICIENT]
    p_t = p[P_ORIFICE_TRANSITION_PRESSURE]
    p_tank = p[P_TANK_PRESSURE]
    if u_dir == 0.0:  # centre position: closed (the orifice laws below give 0 as well)
        return 0.0, 0.0, 0.0
    if u_dir > 0.0:
        q_in = k * u_dir * signed_sqrt(p_h - p_1, p_t)
        return q_in, q_in, -k * u_dir * signed_sqrt(p_2 - p_tank, p_t)
    q_in = -k * u_dir * signed_sqrt(p_h - p_2, p_t)
    return q_in, k * u_dir * signed_sqrt(p_1 - p_tank, p_t), q_in


CYLINDER_FRICTION_SIGN_SCALE = 0.05  # sign(v) of the cylinder friction regularised over this * v_s
SWASH_FRICTION_VELOCITY = 1.0e-3  # rad/s: sign(omega_s) of the swash bearing friction regularised over it


# Which friction terms are on, and the velocity over which each changes sign: the model
# below and the solver's tolerances (solver.model_atol) read the same definitions.
@nb.njit(**JIT)
def spool_friction_on(p):
    return p[P_SPOOL_STATIC_FRICTION] != 0.0 or p[P_SPOOL_COULOMB_FRICTION] != 0.0


@nb.njit(**JIT)
def cylinder_friction_on(p):
    return p[P_CYLINDER_COULOMB_FRICTION] != 0.0 or p[P_CYLINDER_STATIC_FRICTION] != 0.0


@nb.njit(**JIT)
def cylinder_friction_sign_velocity(p):
    """[m/s]"""
    return CYLINDER_FRICTION_SIGN_SCALE * p[P_CYLINDER_STRIBECK_VELOCITY]


N_FRICTION = 3  # friction terms with a regularised sign: spool, swash bearing, cylinder (friction_slopes)
FRICTION_VELOCITIES = np.array([Y_SPOOL_VELOCITY, Y_SWASH_RATE, Y_CYLINDER_VELOCITY], dtype=np.int64)  # their velocities
FRICTION_PAIRS = np.array([1, 0, 2], dtype=np.int64)  # and the STOP_PAIRS row each velocity belongs to


@nb.njit(**JIT)
def friction_slopes(y, p, out):
    """Slope [1/s] of each regularised Coulomb/Stribeck sign term's acceleration with its
    own velocity, ``F / (m v_eps) sech^2(v / v_eps)`` (F: the largest friction force of
    the term, m: the mass or inertia it acts on), into ``out[0:3]`` (spool (12b), swash
    bearing (3b), cylinder (seed 001 sec. 3.4)); 0 where the term is off. On the
    reference bench the bearing's reaches ~5e5 1/s inside its 1 mrad/s zone and ~0
    outside: the solver puts the new slope into its Jacobian when a slope has moved far
    from the one it holds (solver.friction_moved, solver._follow_friction). The reduced model keeps no spool or plate
    inertia: only the cylinder's."""
    for k in range(N_FRICTION):
        out[k] = 0.0
    if p[P_MODEL_REDUCED] < 0.5:
        if spool_friction_on(p):
            v_eps = p[P_SPOOL_FRICTION_VELOCITY]
            force = max(abs(p[P_SPOOL_STATIC_FRICTION]), abs(p[P_SPOOL_COULOMB_FRICTION]))
            out[0] = force / (p[P_SPOOL_MASS] * v_eps) * _sech2(y[Y_SPOOL_VELOCITY] / v_eps)
        if p[P_SWASH_COULOMB_FRICTION] != 0.0:
            c = math.cos(y[Y_SWASH_ANGLE])
            out[1] = abs(p[P_SWASH_COULOMB_FRICTION]) / (swash_inertia(c, p) * SWASH_FRICTION_VELOCITY) * _sech2(
                y[Y_SWASH_RATE] / SWASH_FRICTION_VELOCITY)
    if cylinder_friction_on(p) and not cylinder_bristles_on(p):   # (LuGre's has no sign term)
        v_eps = cylinder_friction_sign_velocity(p)
        force = max(abs(p[P_CYLINDER_STATIC_FRICTION]), abs(p[P_CYLINDER_COULOMB_FRICTION]))
        out[2] = force / (p[P_LOAD_MASS] * v_eps) * _sech2(y[Y_CYLINDER_VELOCITY] / v_eps)


@nb.njit(**JIT)
def _sech2(x):
    if abs(x) > 20.0:
        return 0.0
    c = math.cosh(x)
    return 1.0 / (c * c)


@nb.njit(**JIT)
def cylinder_bristles_on(p):
    """The cylinder's friction is LuGre's dynamic law (a bristle stiffness is set)."""
    return p[P_CYLINDER_BRISTLE_STIFFNESS] > 0.0 and cylinder_friction_on(p)


@nb.njit(**JIT)
def cylinder_friction(v, z, p):
    """Friction of the cylinder [N] and the rate of its bristle deflection dz/dt [m/s].

    Static map (bristle stiffness 0): Stribeck friction ``(F_c + (F_s - F_c)
    exp(-|v/v_s|^delta)) tanh(v/v_eps)`` plus viscous ``b v`` (the seed 001 sec. 4.2.4
    measurement fitted a Fourier map; this is the physical form it approximates); z is
    not used and dz/dt = 0.

    LuGre (Canudas de Wit, Olsson, Astrom, Lischinsky, IEEE TAC 40(3) 1995, eqs (1)-(3)),
    with the same curve as g(v): ``dz/dt = v - sigma_0 |v| z / g(v)``, ``F = sigma_0 z +
    sigma_1 dz/dt + b v``. In steady sliding z = g(v) sign(v) / sigma_0 and F is the static
    map's (their (4)); below breakaway the rod rests on bristles of stiffness sigma_0
    (presliding, no creep) and friction lags a velocity reversal (hysteresis)."""
    f = p[P_CYLINDER_VISCOUS_FRICTION] * v
    if not cylinder_friction_on(p):
        return f, 0.0
    f_c = p[P_CYLINDER_COULOMB_FRICTION]
    f_s = p[P_CYLINDER_STATIC_FRICTION]
    v_s = p[P_CYLINDER_STRIBECK_VELOCITY]
    delta = p[P_CYLINDER_STRIBECK_EXPONENT]   # 2: Gaussian; 1: Tustin (as the spool's, spool_forces)
    sigma_0 = p[P_CYLINDER_BRISTLE_STIFFNESS]
    if sigma_0 > 0.0:
        # g > 0 (LuGre's (3)); floored at 1 % of the larger force, for an F_c of 0
        g = max(_stribeck_curve(v, f_c, f_s, v_s, delta), 0.01 * max(abs(f_c), abs(f_s)))
        dz = v - sigma_0 * abs(v) * z / g
        return f + sigma_0 * z + p[P_CYLINDER_BRISTLE_DAMPING] * dz, dz
    if v != 0.0:   # (at rest the Stribeck term is F_s tanh(0) = 0: its exp and tanh are not
        # evaluated; the same result to the sign of zero, F_s >= 0)
        f += _stribeck_curve(v, f_c, f_s, v_s, delta) * math.tanh(v / cylinder_friction_sign_velocity(p))
    return f, 0.0


@nb.njit(**JIT)
def _stribeck_curve(v, f_c, f_s, v_s, delta):
    """The cylinder's Stribeck curve ``F_c + (F_s - F_c) exp(-|v/v_s|^delta)`` [N] of
    :func:`cylinder_friction` (its g(v) in LuGre); delta 2 squared, not powered."""
    x = (v / v_s) ** 2 if delta == 2.0 else abs(v / v_s) ** delta
    return f_c + (f_s - f_c) * math.exp(-x)


@nb.njit(**JIT)
def pump_leakage(p_h, omega_c, p):
    """Volumetric loss ``q_l(p_h, omega_c)`` [m^3/s], seed 002 (9) with a polynomial as
    Fig. 3: ``c_p p + c_pw p omega + c_w omega``, leakage rising with pressure; plus a
    turbulent gap flow ``c_t sign(p) sqrt(|p|)`` (the orifice law of seed 002 (8), smooth
    below the transition pressure) that the polynomial lacks: 0 unless a bench file sets
    ``leak_turbulent`` [m^3/(s*Pa^0.5)] (the variant rig of the blinded benchmark does)."""
    q = p[P_LEAK_P] * p_h + p[P_LEAK_PW] * p_h * omega_c + p[P_LEAK_W] * omega_c
    if p[P_LEAK_TURBULENT] != 0.0:
        q += p[P_LEAK_TURBULENT] * signed_sqrt(p_h, p[P_ORIFICE_TRANSITION_PRESSURE])
    return q


@nb.njit(**JIT)
def torque_loss(p_h, omega_c, p):
    """Torque loss polynomial ``T_d = sum c_ij p^i omega^j``, seed 002 (6) [N*m], i, j <= 1."""
    return (p[P_TORQUE_LOSS_0] + p[P_TORQUE_LOSS_W] * omega_c + p[P_TORQUE_LOSS_P] * p_h
            + p[P_TORQUE_LOSS_PW] * p_h * omega_c)


@nb.njit(**JIT)
def pump_flow(tan_phi, omega_s, p_h, omega_c, q_d, cos2, p):
    """Delivered pump flow, seed 002 (9) [m^3/s]: ideal - loss + pulling-cylinder
    displacement flow - displacement-system flow q_d (10)."""
    return (displaced_volume(tan_phi, p) / (2.0 * math.pi) * omega_c - pump_leakage(p_h, omega_c, p)
            + p[P_PULLING_AREA] * p[P_ACTUATOR_RADIUS] * omega_s / cos2 - q_d)


@nb.njit(**JIT)
def load_flow(p_h, u, p):
    """Flow through the load throttle, seed 000 (2) [m^3/s], opening limited to [0, 1]."""
    k_l = p[P_LOAD_VALVE_DISCHARGE_COEFFICIENT] * p[P_LOAD_VALVE_AREA] * p[P_ORIFICE_COEFFICIENT]
    opening = min(max(u[U_LOAD_VALVE_OPENING], 0.0), 1.0)
    return k_l * opening * signed_sqrt(p_h - p[P_TANK_PRESSURE], p[P_ORIFICE_TRANSITION_PRESSURE])


@nb.njit(**JIT)
def _swash_inertia_coefficient(p):
    """``r_p^2 m_p n_p / 2 + (m_1 + m_2) r_a^2`` of the inertia (2a) [kg m^2]."""
    r_a = p[P_ACTUATOR_RADIUS]
    return 0.5 * p[P_PISTON_PITCH_RADIUS] ** 2 * p[P_PISTON_MASS] * p[P_N_PISTONS] + (
        p[P_PUSHING_MASS] + p[P_PULLING_MASS]) * r_a * r_a


@nb.njit(**JIT)
def swash_inertia(c, p):
    """Swash plate inertia D_s of seed 002 (2a) [kg m^2] at ``c = cos(phi)``."""
    c2 = c * c
    return p[P_SWASH_INERTIA] + _swash_inertia_coefficient(p) / (c2 * c2)


@nb.njit(**JIT)
def swash_dynamics(phi, c, sin_phi, tan_phi, omega_s, p_a, p_h, omega_c, p):
    """Swash plate acceleration, seed 002 (3b) with (2a), (4a) [rad/s^2].

    Inertia (2a), rebuilt from the kinematics (the pistons at r_p and the actuator
    pistons at r_a move axially with ``r tan(phi)``): ``D_s = J_s + (r_p^2 m_p n_p / 2
    + (m_1 + m_2) r_a^2) / cos^4(phi)``; (2b) ``D_c = J_c + r_p^2 m_p n_p (2 + tan^2 phi)/2``;
    centrifugal term ``Phi_s = dD_c/dphi omega_c^2 / 2 - dD_s/dphi omega_s^2 / 2``.
    """
    r_a = p[P_ACTUATOR_RADIUS]
    cos2 = c * c
    k_p = p[P_PISTON_PITCH_RADIUS] ** 2 * p[P_PISTON_MASS] * p[P_N_PISTONS]
    k_s = _swash_inertia_coefficient(p)
    d_s = p[P_SWASH_INERTIA] + k_s / (cos2 * cos2)
    dds = 4.0 * k_s * sin_phi / (cos2 * cos2 * c)
    ddc = k_p * tan_phi / cos2
    phi_s = 0.5 * ddc * omega_c * omega_c - 0.5 * dds * omega_s * omega_s
    t_s = p[P_SWIVEL_TORQUE_COEFFICIENT] * p_h
    q_s = ((r_a * (p[P_PUSHING_AREA] * p_a - p[P_PULLING_AREA] * p_h - restoring_force(phi, tan_phi, p)) + t_s) / cos2
           - p[P_SWASH_VISCOUS_FRICTION] * omega_s)
    if p[P_SWASH_COULOMB_FRICTION] != 0.0:
        q_s -= p[P_SWASH_COULOMB_FRICTION] * math.tanh(omega_s / SWASH_FRICTION_VELOCITY)
    return (phi_s + q_s) / d_s


@nb.njit(**INLINE)
def unit_part(y, o, dy, voltage, p_h, omega_c, p):
    """One EP unit of seed 002: coil (11), control valve (8), (10), (13), spool (12) or
    (20), swash plate (3) or (23) and pushing cylinder (7) or (25), with the limit stops
    of Remark 1. Its six states are ``y[o:o + 6]`` in layout order (swash angle, swash
    rate, control pressure, coil current, spool position, spool velocity) and their
    derivatives go to ``dy[o:o + 6]``; ``voltage`` [V] on the coil, supply (high)
    pressure ``p_h`` [Pa], shaft speed ``omega_c`` [rad/s], ``p`` the unit's parameters
    (layout.PARAMETERS). Returns ``(omega_s, q_d, tan_phi, cos2, p_a, dphi_free,
    ds_v_free)``: the swash rate the pump flow (9) sees [rad/s], the displacement
    system's supply flow (10) [m^3/s], tan and cos^2 of the swash angle, the control
    pressure (reduced model: the stationary one) [Pa], and, reduced model, the swash and
    spool rates before the stops (the outputs'). The bench and the drive train (two
    units) share it."""
    reduced = p[P_MODEL_REDUCED] >= 0.5
    phi = y[o + Y_SWASH_ANGLE]
    omega_s = y[o + Y_SWASH_RATE]
    p_a = y[o + Y_CONTROL_PRESSURE]
    i = y[o + Y_COIL_CURRENT]
    s_v = y[o + Y_SPOOL_POSITION]
    w_v = y[o + Y_SPOOL_VELOCITY]
    phi_max = p[P_SWASH_MAX_ANGLE]
    r_a = p[P_ACTUATOR_RADIUS]
    a_1 = p[P_PUSHING_AREA]
    cos_phi, sin_phi, tan_phi, cos2 = swash_trig(phi)

    # coil current (11): L di/dt = -R i + u
    dy[o + Y_COIL_CURRENT] = (voltage - p[P_COIL_RESISTANCE] * i) / p[P_COIL_INDUCTANCE]

    if reduced:
        # quasi-stationary control pressure (25)
        p_a = stationary_control_pressure(phi, tan_phi, p_h, p)
        q_a, q_d, f_jet = valve_flows(s_v, p_h, p_a, p)
        # spool (20): k_v ds_v/dt = -c0 s_v - F_fb - F_jet + F_m(i), friction neglected (dither)
        ds_v_free = spool_forces(s_v, 0.0, i, sin_phi, f_jet, p, False) / p[P_SPOOL_VISCOUS_DAMPING]
        ds_v = ds_v_free
        s_max = p[P_SPOOL_MAX_STROKE]
        if (s_v >= s_max and ds_v > 0.0) or (s_v <= -s_max and ds_v < 0.0):
            ds_v = 0.0
        dy[o + Y_SPOOL_POSITION] = ds_v
        dy[o + Y_SPOOL_VELOCITY] = 0.0
        # slow swash dynamics (23): dphi/dt = cos^2(phi) q_a / (A_1 r_a)
        dphi_free = cos2 * q_a / (a_1 * r_a)
        dphi = dphi_free
        if (phi >= phi_max and dphi > 0.0) or (phi <= p[P_SWASH_MIN_ANGLE] and dphi < 0.0):
            dphi = 0.0
        dy[o + Y_SWASH_ANGLE] = dphi
        dy[o + Y_SWASH_RATE] = 0.0
        dy[o + Y_CONTROL_PRESSURE] = 0.0
        omega_s = dphi
    else:
        ds_v_free = 0.0
        dphi_free = 0.0
        q_a, q_d, f_jet = valve_flows(s_v, p_h, p_a, p)
        # spool (12) with limit stops (Remark 1 applied to the spool)
        a_v = spool_forces(s_v, w_v, i, sin_phi, f_jet, p, True) / p[P_SPOOL_MASS]
        s_max = p[P_SPOOL_MAX_STROKE]
        dy[o + Y_SPOOL_POSITION], dy[o + Y_SPOOL_VELOCITY] = stop(s_v, w_v, a_v, -s_max, s_max)
        # swash plate (3a), (3b) with limit stops (Remark 1)
        a_s = swash_dynamics(phi, cos_phi, sin_phi, tan_phi, omega_s, p_a, p_h, omega_c, p)
        dy[o + Y_SWASH_ANGLE], dy[o + Y_SWASH_RATE] = stop(phi, omega_s, a_s, p[P_SWASH_MIN_ANGLE], phi_max)
        # pushing-cylinder pressure (7)
        volume_a = p[P_PUSHING_DEAD_VOLUME] + a_1 * r_a * tan_phi
        q_net_a = -a_1 * r_a * dy[o + Y_SWASH_ANGLE] / cos2 + q_a
        dy[o + Y_CONTROL_PRESSURE] = volume_stiffness(p_a, q_net_a, p) / volume_a * q_net_a
        omega_s = dy[o + Y_SWASH_ANGLE]

    return omega_s, q_d, tan_phi, cos2, p_a, dphi_free, ds_v_free


@nb.njit(**JIT)
def rhs(t, y, u, p, dy):
    """dy/dt of the bench, in place. ``t`` [s], ``y``/``u``/``p`` per layout.py."""
    _bench(t, y, u, p, dy, u, dy, False)


@nb.njit(**JIT)
def rhs_outputs(t, y, u, p, dy, u_out, out):
    """:func:`rhs` at ``(t, y, u)`` and, from the same evaluation of the valves and the
    swash plate's trigonometry, ``outputs(y, u_out, p, out)``, equal to it bit for bit.
    The solver computes the outputs of an output step here, with the next step's first
    right-hand side (same state, the inputs differ); measured, reduced model on the
    mixed scenario: 967 -> 897 ns per output step."""
    _bench(t, y, u, p, dy, u_out, out, True)


@nb.njit(**INLINE)
def _bench(t, y, u, p, dy, u_out, out, with_outputs):
    """The right-hand side (:func:`rhs`); with ``with_outputs`` also the outputs of ``y``
    under inputs ``u_out`` (:func:`outputs`), from the same intermediate values."""
    p_h = y[Y_PUMP_PRESSURE]
    omega_c = shaft_speed(y, p)
    x = y[Y_CYLINDER_POSITION]
    v = y[Y_CYLINDER_VELOCITY]
    p_1 = y[Y_CYLINDER_PRESSURE_A]
    p_2 = y[Y_CYLINDER_PRESSURE_B]
    enabled = u[U_ENABLE] >= 0.5
    reduced = p[P_MODEL_REDUCED] >= 0.5

    # the unit; a disabled rig drives no current
    voltage = u[U_VALVE_VOLTAGE] if enabled else 0.0
    omega_s, q_d, tan_phi, cos2, p_a, dphi_free, ds_v_free = unit_part(y, 0, dy, voltage, p_h, omega_c, p)

    # drive: speed-controlled (seed 002 sec. 4: the dynamics of the shaft are not
    # considered), first-order speed loop on the mean speed; the ripple rides on the
    # shaft speed itself (shaft_speed), as a servo drive's speed fluctuation does (seed 001)
    omega_ref = u[U_DRIVE_SPEED_SETPOINT] if enabled else 0.0
    dy[Y_DRIVE_SPEED] = (omega_ref - y[Y_DRIVE_SPEED]) / p[P_DRIVE_TIME_CONSTANT]
    dy[Y_SHAFT_ANGLE] = omega_c

    q_p = pump_flow(tan_phi, omega_s, p_h, omega_c, q_d, cos2, p)
    # load throttle, seed 000 (2), and relief valve (linear above cracking)
    q_load = load_flow(p_h, u, p)
    q_relief = p[P_RELIEF_GRADIENT] * max(p_h - p[P_RELIEF_CRACK_PRESSURE], 0.0)

    # directional valve and cylinder, seed 001 sec. 3.4 (flow equations of both chambers)
    u_dir = min(max(u[U_DIRECTIONAL_VALVE], -1.0), 1.0) if enabled else 0.0
    q_line, q_1, q_2 = directional_valve_flows(u_dir, p_h, p_1, p_2, p)
    a_c1 = p[P_CYLINDER_AREA_A]
    a_c2 = p[P_CYLINDER_AREA_B]
    q_int = p[P_CYLINDER_INTERNAL_LEAKAGE] * (p_1 - p_2)
    c_ext = p[P_CYLINDER_EXTERNAL_LEAKAGE]
    f_friction, dz = cylinder_friction(v, y[Y_CYLINDER_BRISTLE_DEFLECTION], p)
    dy[Y_CYLINDER_BRISTLE_DEFLECTION] = dz
    force = p_1 * a_c1 - p_2 * a_c2 - p[P_LOAD_FORCE] - f_friction
    dy[Y_CYLINDER_POSITION], dy[Y_CYLINDER_VELOCITY] = stop(x, v, force / p[P_LOAD_MASS], 0.0,
                                                            p[P_CYLINDER_STROKE])
    v_eff = dy[Y_CYLINDER_POSITION]
    q_net_1 = q_1 - a_c1 * v_eff - q_int - c_ext * p_1
    q_net_2 = q_2 + a_c2 * v_eff + q_int - c_ext * p_2
    dy[Y_CYLINDER_PRESSURE_A] = volume_stiffness(p_1, q_net_1, p) / (p[P_CYLINDER_DEAD_VOLUME_A] + a_c1 * x) * q_net_1
    dy[Y_CYLINDER_PRESSURE_B] = volume_stiffness(p_2, q_net_2, p) / (
        p[P_CYLINDER_DEAD_VOLUME_B] + a_c2 * (p[P_CYLINDER_STROKE] - x)) * q_net_2

    # line volume pressure, seed 002 (18) with the bench's outflows
    q_net_h = q_p - q_load - q_relief - q_line
    dy[Y_PUMP_PRESSURE] = volume_stiffness(p_h, q_net_h, p) / p[P_LINE_VOLUME] * q_net_h
    cavitation_floor(y, p, dy)

    if with_outputs:  # as outputs(y, u_out, p, out) computes them
        full = out[N_OUTPUTS:]
        for k in range(y.shape[0]):
            full[k] = y[k]
        if reduced:
            full[Y_CONTROL_PRESSURE] = p_a
            full[Y_SWASH_RATE] = dphi_free
            full[Y_SPOOL_VELOCITY] = ds_v_free
        q_p_out = pump_flow(tan_phi, full[Y_SWASH_RATE], p_h, omega_c, q_d, cos2, p)
        _fill_outputs(full, tan_phi, omega_c, q_p_out, load_flow(p_h, u_out, p), p, out)


PRESSURE_STATES = (Y_CONTROL_PRESSURE, Y_PUMP_PRESSURE, Y_CYLINDER_PRESSURE_A, Y_CYLINDER_PRESSURE_B)


CAVITATION_BAND = 0.5e5  # Pa: width above the floor over which a falling pressure slows down


@nb.njit(**INLINE)
def cavitation_floor(y, p, dy):
    """No oil volume's pressure falls below the cavitation pressure [Pa gauge]: a volume
    drawn empty there releases gas/vapour instead (the usual lumped treatment, e.g.
    Merritt sec. 2.5: the effective bulk modulus collapses near the vapour pressure; the
    vapour volume itself is not tracked, so refilling it costs no flow). A falling
    pressure within CAVITATION_BAND of the floor is slowed by the smoothstep
    ``3 z^2 - 2 z^3`` of its distance z to the floor (1 at the band's top, 0 on the
    floor), so it approaches the floor without crossing it and the right-hand side
    stays continuously differentiable in the pressure (a hard stop made the frozen
    Jacobian of the W-method wrong at every contact). A rising pressure is not slowed."""
    p_cav = p[P_CAVITATION_PRESSURE]
    for j in PRESSURE_STATES:
        if dy[j] < 0.0:
            z = (y[j] - p_cav) / CAVITATION_BAND
            if z < 1.0:
                z = max(z, 0.0)
                dy[j] *= z * z * (3.0 - 2.0 * z)


@nb.njit(**JIT)
def beyond_stop(y, p):
    """True if a limited state (swash angle, spool, cylinder) is past its stop."""
    return (y[Y_SWASH_ANGLE] > p[P_SWASH_MAX_ANGLE] or y[Y_SWASH_ANGLE] < p[P_SWASH_MIN_ANGLE]

            or abs(y[Y_SPOOL_POSITION]) > p[P_SPOOL_MAX_STROKE]
            or y[Y_CYLINDER_POSITION] > p[P_CYLINDER_STROKE] or y[Y_CYLINDER_POSITION] < 0.0)


@nb.njit(**JIT)
def _clamp(y, i_x, i_v, lo, hi):
    if y[i_x] > hi:
        y[i_x] = hi
        y[i_v] = min(y[i_v], 0.0)
        return True
    if y[i_x] < lo:
        y[i_x] = lo
        y[i_v] = max(y[i_v], 0.0)
        return True
    return False


STOP_HIT = 1   # project(): a limited state was set onto its stop
FLOOR_HIT = 2  # project(): an oil pressure was set onto the cavitation floor
# the limited states as (position, velocity) pairs, each held at its stops by stop()
STOP_PAIRS = np.array([[Y_SWASH_ANGLE, Y_SWASH_RATE], [Y_SPOOL_POSITION, Y_SPOOL_VELOCITY],
                       [Y_CYLINDER_POSITION, Y_CYLINDER_VELOCITY]], dtype=np.int64)


@nb.njit(**JIT)
def stop_bounds(p, k):
    """(lower, upper) stop of pair ``STOP_PAIRS[k]`` [rad or m] (seed 002 Remark 1; the
    cylinder's end stops at 0 and its stroke), as :func:`project` enforces them."""
    if k == 0:
        return p[P_SWASH_MIN_ANGLE], p[P_SWASH_MAX_ANGLE]
    if k == 1:
        return -p[P_SPOOL_MAX_STROKE], p[P_SPOOL_MAX_STROKE]
    return 0.0, p[P_CYLINDER_STROKE]


@nb.njit(**JIT)
def held_on_stop(y, dy, p, k):
    """True if stop pair ``STOP_PAIRS[k]`` sits on one of its stops and stop() holds it
    there (its position and velocity rates ``dy`` exactly 0)."""
    i_x = STOP_PAIRS[k, 0]
    if dy[i_x] != 0.0 or dy[STOP_PAIRS[k, 1]] != 0.0:
        return False
    lo, hi = stop_bounds(p, k)
    return y[i_x] >= hi or y[i_x] <= lo


@nb.njit(**INLINE)
def project(y, p):
    """Enforce the limit stops after a step (seed 002 Remark 1): a state past its stop is
    set onto it and its velocity into the stop removed (inelastic contact). Wraps the
    shaft angle to [0, 2 pi). Returns 0, or the flags STOP_HIT | FLOOR_HIT of what was
    reached."""
    hit = STOP_HIT if _clamp(y, Y_SWASH_ANGLE, Y_SWASH_RATE, p[P_SWASH_MIN_ANGLE], p[P_SWASH_MAX_ANGLE]) else 0
    if _clamp(y, Y_SPOOL_POSITION, Y_SPOOL_VELOCITY, -p[P_SPOOL_MAX_STROKE], p[P_SPOOL_MAX_STROKE]):
        hit |= STOP_HIT
    if _clamp(y, Y_CYLINDER_POSITION, Y_CYLINDER_VELOCITY, 0.0, p[P_CYLINDER_STROKE]):
        hit |= STOP_HIT
    for j in PRESSURE_STATES:  # cavitation floor (see cavitation_floor)
        if y[j] < p[P_CAVITATION_PRESSURE]:
            y[j] = p[P_CAVITATION_PRESSURE]
            hit |= FLOOR_HIT
    if y[Y_SHAFT_ANGLE] >= 2.0 * math.pi or y[Y_SHAFT_ANGLE] < 0.0:
        y[Y_SHAFT_ANGLE] = y[Y_SHAFT_ANGLE] % (2.0 * math.pi)
    return hit


@nb.njit(**JIT)
def outputs(y, u, p, out):
    """Bench quantities a sensor sees, in the order of :data:`OUTPUTS` (SI units).
    ``out`` needs N_OUTPUTS + N_STATES slots: the tail is scratch (the full state, with
    the reduced model's quasi-stationary states filled in: control pressure (25), swash
    rate (23), spool velocity (20))."""
    full = out[N_OUTPUTS:]
    for k in range(y.shape[0]):
        full[k] = y[k]
    phi = y[Y_SWASH_ANGLE]
    p_h = y[Y_PUMP_PRESSURE]
    _cos_phi, sin_phi, tan_phi, cos2 = swash_trig(phi)
    if p[P_MODEL_REDUCED] >= 0.5:
        p_a = stationary_control_pressure(phi, tan_phi, p_h, p)
        q_a, q_d, f_jet = valve_flows(y[Y_SPOOL_POSITION], p_h, p_a, p)
        full[Y_CONTROL_PRESSURE] = p_a
        full[Y_SWASH_RATE] = cos2 * q_a / (p[P_PUSHING_AREA] * p[P_ACTUATOR_RADIUS])
        full[Y_SPOOL_VELOCITY] = spool_forces(y[Y_SPOOL_POSITION], 0.0, y[Y_COIL_CURRENT], sin_phi, f_jet, p,
                                              False) / p[P_SPOOL_VISCOUS_DAMPING]
    else:
        _q_a, q_d, _f = valve_flows(y[Y_SPOOL_POSITION], p_h, y[Y_CONTROL_PRESSURE], p)
    omega_c = shaft_speed(full, p)
    q_p = pump_flow(tan_phi, full[Y_SWASH_RATE], p_h, omega_c, q_d, cos2, p)
    _fill_outputs(full, tan_phi, omega_c, q_p, load_flow(p_h, u, p), p, out)


@nb.njit(**INLINE)
def _fill_outputs(full, tan_phi, omega_c, q_p, q_load, p, out):
    """``out[:N_OUTPUTS]`` from the full state ``full`` and the flows (see :func:`outputs`)."""
    p_h = full[Y_PUMP_PRESSURE]
    # shaft torque: ideal (seed 002 (4b), V_p p_h / 2 pi) plus the torque loss (6)
    torque = displaced_volume(tan_phi, p) / (2.0 * math.pi) * p_h + torque_loss(p_h, omega_c, p)
    out[0] = p_h
    out[1] = full[Y_CONTROL_PRESSURE]
    out[2] = full[Y_SWASH_ANGLE]
    out[3] = full[Y_COIL_CURRENT]
    out[4] = full[Y_SPOOL_POSITION]
    out[5] = omega_c
    out[6] = torque
    out[7] = q_p
    out[8] = q_load
    out[9] = full[Y_CYLINDER_POSITION]
    out[10] = full[Y_CYLINDER_PRESSURE_A]
    out[11] = full[Y_CYLINDER_PRESSURE_B]
    out[12] = tan_phi / p[P_TAN_SWASH_MAX_ANGLE]  # normalised displacement alpha (derive: tan(phi_max))
    out[13] = q_p * p_h  # hydraulic output power [W]
    out[14] = torque * omega_c  # shaft input power [W]


N_STATES = len(STATES)
OUTPUTS = ("pump_pressure", "control_pressure", "swash_angle", "coil_current", "spool_position",
           "drive_speed", "drive_torque", "pump_flow", "load_flow", "cylinder_position",
           "cylinder_pressure_a", "cylinder_pressure_b", "displacement_ratio", "hydraulic_power",
           "shaft_power")
N_OUTPUTS = len(OUTPUTS)
OUT_WIDTH = N_OUTPUTS + N_STATES  # rows given to outputs() carry this much (tail = scratch)


# --- structure of the Jacobian ---------------------------------------------------------
# Which states each derivative reads (row: derivative, entries: states), read off rhs()
# above; the solver perturbs columns that share no row together (fewer rhs calls per
# finite-difference Jacobian). test_ep_bench.py checks it against dense finite
# differences at random states, inputs and effect magnitudes: a new dependency in rhs()
# must be added here.
_SWASH = ("swash_angle", "swash_rate", "control_pressure", "pump_pressure", "drive_speed", "shaft_angle")
_SPOOL = ("swash_angle", "control_pressure", "coil_current", "spool_position", "spool_velocity", "pump_pressure")
_CYLINDER = ("cylinder_position", "cylinder_velocity", "cylinder_pressure_a", "cylinder_pressure_b")
_DETAILED_READS = {
    "swash_angle": _SWASH,            # stop(phi, omega_s, a_s), a_s from (3b), (4a)
    "swash_rate": _SWASH,
    "control_pressure": _SWASH + ("spool_position",),   # (7): dphi, q_a(s_v, p_h, p_a), V_a(phi)
    "coil_current": ("coil_current",),                  # (11)
    "spool_position": _SPOOL,         # (12) with f_jet (13), feedback (14)
    "spool_velocity": _SPOOL,
    "pump_pressure": _SWASH + ("spool_position", "cylinder_pressure_a", "cylinder_pressure_b"),  # (18), (9), (10)
    "drive_speed": ("drive_speed",),
    "cylinder_position": _CYLINDER,
    "cylinder_velocity": _CYLINDER + ("cylinder_bristle_deflection",),   # LuGre's F = sigma_0 z + ...
    "cylinder_pressure_a": _CYLINDER + ("pump_pressure",),
    "cylinder_pressure_b": _CYLINDER + ("pump_pressure",),
    "shaft_angle": ("drive_speed", "shaft_angle"),
    "cylinder_bristle_deflection": ("cylinder_velocity", "cylinder_bristle_deflection"),   # LuGre (1)
}
_REDUCED_PLATE = ("swash_angle", "spool_position", "pump_pressure")  # (23) with p_a from (25)
_REDUCED_READS = {
    **_DETAILED_READS,
    "swash_angle": _REDUCED_PLATE,
    "swash_rate": (),
    "control_pressure": (),
    "spool_position": _REDUCED_PLATE + ("coil_current",),  # (20)
    "spool_velocity": (),
    "pump_pressure": _REDUCED_PLATE + ("drive_speed", "shaft_angle", "cylinder_pressure_a", "cylinder_pressure_b"),
}


def jacobian_pattern(reduced: bool) -> np.ndarray:
    """Boolean (N_STATES, N_STATES): True where d(dy_row)/d(y_col) can be nonzero."""
    index = {name: i for i, (name, _unit) in enumerate(STATES)}
    pattern = np.zeros((len(STATES), len(STATES)), dtype=np.bool_)
    for row, reads in (_REDUCED_READS if reduced else _DETAILED_READS).items():
        pattern[index[row], [index[c] for c in reads]] = True
    return pattern
