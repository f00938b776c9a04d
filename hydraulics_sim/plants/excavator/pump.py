"""The load-sensing pump of seed 000 (Casappa MVP60, 84 cm^3/rev at 1000 rpm) on its test
stand (the paper's Fig. 13): flow compensator (FC) and pressure compensator (PC) as
white-box spool valves, the swash plate as the paper's grey box.

Equations (seed 000 = SAE 2011-01-2278; units SI unless said):

- (1) pressure rise in a control volume, dp/dt = beta / V (sum Q - dV/dt): the pump's
  outlet, the FC's output line, the control piston's chamber. The paper's density as a
  function of pressure is left out: beta and rho are constant (their ratio is what (1) uses).
- (2) orifice flow Q = Cd A sqrt(2 |dp| / rho) sign(dp), with Cd evaluated from the flow
  number lambda = D_h / nu sqrt(2 |dp| / rho) as Cd = Cd_max tanh(2 lambda / lambda_crit)
  (the paper: "the instantaneous coefficient of discharge ... as a function of Reynolds
  number"; this is AMESim's law, whose tool the paper used). It also makes the flow laminar,
  proportional to dp, near dp = 0.
- (3) annular leakage past the FC's metering land, Q = pi R h^3 / (6 mu) dp / L.
- (4) Newton's law for each spool and for the control piston.
- (5) flow force on a metering edge F = 2 Cd A dp cos(theta), theta = 69 deg, acting to close it.
- friction with the Stribeck effect on each spool (the paper: Karnopp's model, static and
  dynamic coefficients constant): (F_c + (F_s - F_c) exp(-(v / v_s)^2)) tanh(v / v_stick)
  + c v. Karnopp's stick band |v| < v_stick is the steep regularised sign here (the EP
  bench's smooth form): with the band's switch in the right-hand side, scipy's Radau took
  255,000 steps for the first 8 ms of a start and then gave up.
- (6)/(7) the grey-box swash plate balance, control pressure against system pressure [bar]:
  P_C = 0.362 P_S + 6.02 to leave the maximum angle (6), P_C = 0.233 P_S + 8.50 at any
  intermediate angle (7), 0.233 = 0.644 * 0.362 (the paper's correction factor). It is
  realised, as in the paper's Fig. 10, as a force on the control piston
  A_c (k P_S + P_0) against its pressure force A_c P_C: (k, P_0) = (0.362, 6.02 bar) at
  the stop and (0.233, 8.50 bar) once the piston has moved balance_switch_travel off it
  (blended linearly over that travel, a choice: the paper switches "with a constant value").
- the drain orifice (element 13) from the outlet to the case: the pump's internal leakage;
  the end stops (element 12) as stiff contacts; the ideal pump (element 14):
  Q = D_max (1 - x_c / stroke) omega, the displacement linear in the control piston's
  travel (the paper measures that travel with an LVDT and converts it to an angle).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from hydraulics_sim.compiled import JIT
from hydraulics_sim.plants.excavator.layout import INPUTS, N_PARAMS, N_STATES, P, PARAMETERS, S, STATES

BAR = 1.0e5

# state slots
Y_PS, Y_PF, Y_PC = S["pump_pressure"], S["fc_line_pressure"], S["control_pressure"]
Y_XC, Y_VC = S["control_piston_position"], S["control_piston_velocity"]
Y_XF, Y_VF = S["fc_spool_position"], S["fc_spool_velocity"]
Y_XP, Y_VP = S["pc_spool_position"], S["pc_spool_velocity"]

# parameter slots (numba reads them as compile-time constants)
BETA, RHO, NU, P_T = P["bulk_modulus"], P["density"], P["kinematic_viscosity"], P["tank_pressure"]
CD, LAMBDA_CRIT = P["discharge_coefficient"], P["critical_flow_number"]
D_MAX, ALPHA_MAX, V_PUMP, A_DRAIN = (P["max_displacement"], P["max_swash_angle"], P["pump_volume"],
                                     P["drain_orifice_area"])
A_C, X_C_MAX, V_C0, M_C, C_C = (P["control_piston_area"], P["control_piston_stroke"], P["control_dead_volume"],
                                P["control_piston_mass"], P["control_piston_damping"])
K_STOP, P0_STOP, K_CORR, P0_RUN, X_SWITCH = (P["balance_gain_at_stop"], P["balance_offset_at_stop"],
                                             P["balance_correction"], P["balance_offset_running"],
                                             P["balance_switch_travel"])
A_BLEED, A_CTRL = P["bleed_orifice_area"], P["control_orifice_area"]
FC_A, FC_M, FC_K, FC_F0, FC_K2, FC_X2 = (P["fc_area"], P["fc_mass"], P["fc_spring_rate"], P["fc_spring_preload"],
                                         P["fc_snubber_rate"], P["fc_snubber_travel"])
FC_XP, FC_XT, FC_W, FC_XMAX, FC_V = (P["fc_supply_opening"], P["fc_tank_closing"], P["fc_port_width"],
                                     P["fc_stroke"], P["fc_line_volume"])
FC_FS, FC_FC, FC_VS, FC_CV = (P["fc_static_friction"], P["fc_coulomb_friction"], P["fc_stribeck_velocity"],
                              P["fc_viscous_friction"])
FC_R, FC_H, FC_L = P["fc_radius"], P["fc_clearance"], P["fc_land_length"]
PC_A, PC_M, PC_K, PC_F0 = P["pc_area"], P["pc_mass"], P["pc_spring_rate"], P["pc_spring_preload"]
PC_XP, PC_XF, PC_W, PC_XMAX = P["pc_supply_opening"], P["pc_pass_closing"], P["pc_port_width"], P["pc_stroke"]
PC_FS, PC_FC, PC_VS, PC_CV = (P["pc_static_friction"], P["pc_coulomb_friction"], P["pc_stribeck_velocity"],
                              P["pc_viscous_friction"])
THETA, V_STICK, K_END, C_END = P["flow_force_angle"], P["stick_velocity"], P["stop_stiffness"], P["stop_damping"]
RELIEF_CRACK, RELIEF_GRADIENT = P["relief_crack_pressure"], P["relief_gradient"]
SWASH_FC, LEAK_COMP, AIR, AIR_N, TAU_LS = (P["swash_coulomb_friction"], P["compensator_leakage"], P["air_fraction"],
                                          P["air_polytropic_index"], P["ls_line_time_constant"])

U_AREA, U_PL, U_OMEGA = 0, 1, 2
N_PUMP_FLOWS = 9   # the pump's own flows in ``q`` (see ``pump_flows``); a load's come after


@nb.njit(**JIT)
def orifice(area, dp, p):
    """(2) with Cd(lambda): the volume flow [m^3/s] through ``area`` [m^2] under ``dp`` [Pa]
    (signed, from the upstream side), hydraulic diameter that of a circle of the same area."""
    if area <= 0.0:
        return 0.0
    speed = math.sqrt(2.0 * abs(dp) / p[RHO])          # m/s, Bernoulli's
    d_h = math.sqrt(4.0 * area / math.pi)
    cd = p[CD] * math.tanh(2.0 * d_h * speed / p[NU] / p[LAMBDA_CRIT])
    return math.copysign(cd * area * speed, dp)


@nb.njit(**JIT)
def bulk_modulus(pressure, p):
    """The oil's bulk modulus [Pa] at gauge ``pressure`` [Pa] in (1): beta, or with entrained
    air (the ``entrained_air`` effect) the mixture law of Merritt, Hydraulic Control
    Systems, sec. 2.5: air volume fraction x at atmospheric p0, polytropic index n,
    beta_e = beta (1 + x (p0/p)^(1/n)) / (1 + x (p0/p)^(1/n) beta / (n p)), p absolute.
    ``air_fraction = 0``: beta exactly."""
    beta = p[BETA]
    x = p[AIR]
    if x <= 0.0:
        return beta
    p_abs = max(pressure + 1.0e5, 1.0e4)
    r = x * (1.0e5 / p_abs) ** (1.0 / p[AIR_N])
    return beta * (1.0 + r) / (1.0 + r * beta / (p[AIR_N] * p_abs))


@nb.njit(**JIT)
def flow_force(area, dp, p):
    """(5): 2 Cd A dp cos(theta) [N], the magnitude of the force that closes a metering edge
    (Cd at its turbulent value)."""
    return 2.0 * p[CD] * area * abs(dp) * math.cos(p[THETA])


@nb.njit(**JIT)
def friction(v, f_s, f_c, v_s, c_v, v_stick):
    """Static, Coulomb and viscous friction with the Stribeck effect [N] (see the module
    docstring: Karnopp's stick band as a steep regularised sign over ``v_stick``)."""
    return (f_c + (f_s - f_c) * math.exp(-(v / v_s) ** 2)) * math.tanh(v / v_stick) + c_v * v


@nb.njit(**JIT)
def end_stops(x, v, lo, hi, p):
    """Element 12 and the spools' stops as stiff, damped (Kelvin-Voigt) contacts that only
    push [N]. (Damping only while moving into the stop switched with the sign of v at
    rest on it: Radau's steps fell to 1e-8 s.)"""
    if x < lo:
        return max(0.0, p[K_END] * (lo - x) - p[C_END] * v)
    if x > hi:
        return min(0.0, -p[K_END] * (x - hi) - p[C_END] * v)
    return 0.0


@nb.njit(**JIT)
def balance(x_c, p_s, p):
    """(6)/(7) as the pressure [Pa] on the control piston that holds the swash plate:
    (6) at the maximum-angle stop, (7) from balance_switch_travel on, linear between."""
    w = min(1.0, max(0.0, x_c / p[X_SWITCH]))
    k = p[K_STOP] * (1.0 - w + w * p[K_CORR])
    p0 = p[P0_STOP] * (1.0 - w) + p[P0_RUN] * w
    return k * p_s + p0


@nb.njit(**JIT)
def displacement_fraction(x_c, p):
    """The ideal pump (element 14): D / D_max, linear in the control piston's travel."""
    return min(1.0, max(0.0, 1.0 - x_c / p[X_C_MAX]))


@nb.njit(**JIT)
def pump_flows(y, omega, p, q):
    """The pump's own flows [m^3/s] into ``q[0:N_PUMP_FLOWS]``: 0 pump (ideal), 1 drain
    orifice, 2 FC P->line, 3 FC line->T, 4 FC land leakage P->line (3), 5 PC line->piston,
    6 PC P->piston, 7 bleed S1 piston->T, 8 the main relief valve P->T."""
    p_s, p_f, p_c = y[Y_PS], y[Y_PF], y[Y_PC]
    x_f, x_p = y[Y_XF], y[Y_XP]
    q[0] = p[D_MAX] * displacement_fraction(y[Y_XC], p) * omega
    q[1] = orifice(p[A_DRAIN], p_s - p[P_T], p)
    q[2] = orifice(p[FC_W] * max(0.0, x_f - p[FC_XP]), p_s - p_f, p)
    q[3] = orifice(p[FC_W] * max(0.0, p[FC_XT] - x_f), p_f - p[P_T], p)
    mu = p[NU] * p[RHO]
    q[4] = math.pi * p[FC_R] * p[FC_H] ** 3 / (6.0 * mu) * (p_s - p_f) / p[FC_L]
    q[5] = orifice(min(p[A_CTRL], p[PC_W] * max(0.0, p[PC_XF] - x_p)), p_f - p_c, p)
    q[6] = orifice(p[PC_W] * max(0.0, x_p - p[PC_XP]), p_s - p_c, p)
    q[7] = orifice(p[A_BLEED], p_c - p[P_T], p)
    # the main relief valve (not in the paper's pump model; every LS circuit has one): a
    # linear characteristic above its cracking pressure. Without it the outlet spiked to
    # 287 bar, above the PC's 250, when Table 2 closed every section at once.
    q[8] = p[RELIEF_GRADIENT] * max(0.0, p_s - p[RELIEF_CRACK])


@nb.njit(**JIT)
def flows(y, u, p, q):
    """Every flow of the stand [m^3/s] into ``q``: the pump's (``pump_flows``) and
    N_PUMP_FLOWS, the load (the ball valve)."""
    pump_flows(y, u[U_OMEGA], p, q)
    # the stand's relief valve downstream of the ball valve only takes flow
    q[N_PUMP_FLOWS] = max(0.0, orifice(u[U_AREA], y[Y_PS] - u[U_PL], p))


@nb.njit(**JIT)
def pump_part(y, p_ls, q_load, p, dy, q):
    """dy/dt of the pump's 9 states (y[0:9]) with the flows ``q[0:N_PUMP_FLOWS]`` of ``pump_flows``, the
    load-sensed pressure ``p_ls`` [Pa] on the FC's chamber D and ``q_load`` [m^3/s] taken
    from the outlet: the part the stand and the excavator share."""
    p_s, p_f, p_c = y[Y_PS], y[Y_PF], y[Y_PC]
    x_c, v_c = y[Y_XC], y[Y_VC]
    x_f, v_f = y[Y_XF], y[Y_VF]
    x_p, v_p = y[Y_XP], y[Y_VP]
    # (1) for the three volumes
    # the compensator_leakage effect: worn lands pass oil from the outlet into the control chamber
    leak = p[LEAK_COMP] * (p_s - p_c)
    dy[Y_PS] = bulk_modulus(p_s, p) / p[V_PUMP] * (q[0] - q[1] - q[2] - q[4] - q[6] - q[8] - q_load - leak)
    dy[Y_PF] = bulk_modulus(p_f, p) / p[FC_V] * (q[2] + q[4] - q[3] - q[5])
    v_ctrl = p[V_C0] + p[A_C] * x_c
    dy[Y_PC] = bulk_modulus(p_c, p) / v_ctrl * (q[5] + q[6] - q[7] + leak - p[A_C] * v_c)
    # (4) the control piston against the grey-box balance (6)/(7); the swash_friction
    # effect: Coulomb friction of the plate's bearings and slippers, on the piston
    f = p[A_C] * (p_c - balance(x_c, p_s, p)) - p[C_C] * v_c + end_stops(x_c, v_c, 0.0, p[X_C_MAX], p)
    if p[SWASH_FC] > 0.0:
        f -= p[SWASH_FC] * math.tanh(v_c / p[V_STICK])
    dy[Y_XC] = v_c
    dy[Y_VC] = f / p[M_C]
    # (4) the FC spool: pump pressure on chamber A against the LS pressure on chamber D and
    # the double spring; flow forces (5) close the open edge
    spring = p[FC_F0] + p[FC_K] * x_f + p[FC_K2] * max(0.0, x_f - p[FC_X2])
    f = (p_s - p_ls) * p[FC_A] - spring
    f -= flow_force(p[FC_W] * max(0.0, x_f - p[FC_XP]), p_s - p_f, p)
    f += flow_force(p[FC_W] * max(0.0, p[FC_XT] - x_f), p_f - p[P_T], p)
    f -= friction(v_f, p[FC_FS], p[FC_FC], p[FC_VS], p[FC_CV], p[V_STICK])
    dy[Y_XF] = v_f
    dy[Y_VF] = (f + end_stops(x_f, v_f, 0.0, p[FC_XMAX], p)) / p[FC_M]
    # (4) the PC spool: pump pressure against its spring (spring chamber at tank)
    f = (p_s - p[P_T]) * p[PC_A] - p[PC_F0] - p[PC_K] * x_p
    f -= flow_force(p[PC_W] * max(0.0, x_p - p[PC_XP]), p_s - p_c, p)
    f += flow_force(p[PC_W] * max(0.0, p[PC_XF] - x_p), p_f - p_c, p)
    f -= friction(v_p, p[PC_FS], p[PC_FC], p[PC_VS], p[PC_CV], p[V_STICK])
    dy[Y_XP] = v_p
    dy[Y_VP] = (f + end_stops(x_p, v_p, 0.0, p[PC_XMAX], p)) / p[PC_M]


@nb.njit(**JIT)
def rhs(y, u, p, dy, q):
    """dy/dt of the pump on its stand; ``q`` (len(FLOWS)) receives the flows (see ``flows``)."""
    flows(y, u, p, q)
    pump_part(y, u[U_PL], q[N_PUMP_FLOWS], p, dy, q)


# ---------------------------------------------------------------- parameters

@dataclass(frozen=True)
class PumpDesign:
    """The design values behind the parameter vector, each with where it comes from.

    The seed gives the displacement (84 cm^3/rev), the speed (1000 rpm), the balance
    (6)/(7) with 0.644, the FC's and PC's opening travels (3.90 / 2.10 mm), the margin
    (about 17 bar) and the jet angle (69 deg); the rest are chosen for a pump of this size
    (a 60 cm^3 class LS pump's control block: 6 mm FC spool, 4 mm PC spool, a 25 mm control
    piston with 15 mm stroke, a 0.8 mm damping orifice in its line) and said here.
    """

    margin: float = 17.0 * BAR             # the FC's set differential pressure (seed: about 17 bar)
    pc_set: float = 250.0 * BAR            # the PC's set pressure (chosen; the stand's relief goes to 315 bar)
    fc_supply_opening: float = 3.90e-3     # seed: the FC opens a flow path above 3.90 mm
    fc_tank_closing: float = 3.60e-3       # chosen: 0.3 mm overlap below it
    pc_supply_opening: float = 2.10e-3     # seed: the PC opens a flow path above 2.10 mm
    # chosen: a 0.1 mm underlap. Where the PC meters, the FC's line still reaches the
    # piston, so a destroke demand of the FC is never locked out (with a 0.1 mm overlap
    # instead, a start that overshot to the PC's setting stayed there with the FC cut off:
    # the pump held 252 bar against a 200 bar load with 52 bar across the FC)
    pc_pass_closing: float = 2.20e-3
    fc_diameter: float = 6.0e-3
    pc_diameter: float = 4.0e-3
    fc_spring_rate: float = 4.0e4          # N/m (0.07 mm per bar)
    pc_spring_rate: float = 3.0e4          # N/m


def parameters(design: PumpDesign | None = None, **override: float) -> np.ndarray:
    """The parameter vector of ``design`` (defaults: :class:`PumpDesign`); ``override``
    sets any slot of :data:`PARAMETERS` by name."""
    d = design or PumpDesign()
    fc_area = math.pi * d.fc_diameter ** 2 / 4.0
    pc_area = math.pi * d.pc_diameter ** 2 / 4.0
    # the margin holds where the supply edge cracks open: in steady regulation the FC feeds the
    # bleed S1 and the land leakage, so it sits just above that edge
    fc_null = d.fc_supply_opening
    values = {
        "bulk_modulus": 1.5e9, "density": 850.0, "kinematic_viscosity": 46e-6, "tank_pressure": 0.0,
        "discharge_coefficient": 0.7, "critical_flow_number": 1000.0,
        "max_displacement": 84e-6 / (2.0 * math.pi), "max_swash_angle": math.radians(17.0),
        "pump_volume": 1.0e-3,              # outlet, hose and the stand's manifold
        "drain_orifice_area": 2.5e-7,       # ~2.5 l/min to the case at 250 bar
        "relief_crack_pressure": 270.0 * BAR,   # 20 bar above the PC: it never opens while the PC governs
        "relief_gradient": 84e-6 * 1000 / 60 / (10.0 * BAR),   # the pump's whole flow 10 bar above cracking
        "control_piston_area": math.pi * 0.025 ** 2 / 4.0, "control_piston_stroke": 15e-3,
        "control_dead_volume": 5.0e-6, "control_piston_mass": 0.8, "control_piston_damping": 400.0,
        "balance_gain_at_stop": 0.362, "balance_offset_at_stop": 6.02 * BAR,
        "balance_correction": 0.644, "balance_offset_running": 8.50 * BAR, "balance_switch_travel": 0.1e-3,
        "bleed_orifice_area": math.pi * 0.4e-3 ** 2 / 4.0,
        "fc_area": fc_area, "fc_mass": 0.015, "fc_spring_rate": d.fc_spring_rate,
        "fc_spring_preload": d.margin * fc_area - d.fc_spring_rate * fc_null,
        "fc_snubber_rate": 2.0e4, "fc_snubber_travel": 4.5e-3,
        "fc_supply_opening": d.fc_supply_opening, "fc_tank_closing": d.fc_tank_closing,
        "fc_port_width": 1.0e-3, "fc_stroke": 6.0e-3, "fc_line_volume": 2.0e-6,
        "fc_static_friction": 1.0, "fc_coulomb_friction": 0.6, "fc_stribeck_velocity": 5e-3,
        "fc_viscous_friction": 5.0,
        "fc_radius": 0.5 * d.fc_diameter, "fc_clearance": 5e-6, "fc_land_length": 1.0e-3,
        "pc_area": pc_area, "pc_mass": 0.010, "pc_spring_rate": d.pc_spring_rate,
        "pc_spring_preload": d.pc_set * pc_area - d.pc_spring_rate * d.pc_supply_opening,
        "pc_supply_opening": d.pc_supply_opening, "pc_pass_closing": d.pc_pass_closing,
        "pc_port_width": 2.0e-3, "pc_stroke": 4.0e-3,
        "control_orifice_area": math.pi * 0.8e-3 ** 2 / 4.0,
        "pc_static_friction": 1.5, "pc_coulomb_friction": 1.0, "pc_stribeck_velocity": 5e-3,
        "pc_viscous_friction": 5.0,
        "flow_force_angle": math.radians(69.0), "stick_velocity": 1e-4,
        "stop_stiffness": 1.0e7, "stop_damping": 2.0e3,
        # the effects beyond the paper: off (effects.py; a bench file switches them on)
        "swash_coulomb_friction": 0.0, "compensator_leakage": 0.0, "air_fraction": 0.0,
        "air_polytropic_index": 1.0, "ls_line_time_constant": 0.0,
    }
    unknown = set(override) - set(values)
    if unknown:
        raise KeyError(f"unknown pump parameter(s) {sorted(unknown)}; known: {[n for n, _ in PARAMETERS]}")
    values.update(override)
    p = np.array([values[name] for name, _unit in PARAMETERS], dtype=np.float64)
    assert p.size == N_PARAMS
    return p


# ---------------------------------------------------------------- simulation

@dataclass
class Run:
    """A simulated run: ``t`` [s], ``y`` (states by name), ``q`` (flows by name) and the
    inputs by name, each an array over ``t``."""

    t: np.ndarray
    y: dict
    q: dict
    u: dict

    def swash_angle(self, p: np.ndarray) -> np.ndarray:
        """The swash angle [rad] from the control piston's travel (the ideal pump's linear law)."""
        fraction = np.clip(1.0 - self.y["control_piston_position"] / p[X_C_MAX], 0.0, 1.0)
        return np.arctan(fraction * math.tan(p[ALPHA_MAX]))


FLOWS = ("pump_ideal", "drain", "fc_supply", "fc_tank", "fc_land_leakage", "pc_pass", "pc_supply",
         "bleed", "relief", "load")


def rest_state(p: np.ndarray, pressure: float = 0.0) -> np.ndarray:
    """Everything at ``pressure`` (the tank's by default), the pump at its maximum angle, the
    spools on their seats."""
    y = np.zeros(N_STATES)
    y[[Y_PS, Y_PF, Y_PC]] = max(pressure, p[P_T])
    return y


def regulating_state(p: np.ndarray, load_pressure: float, displacement: float = 0.5,
                     margin: float = 17.0 * BAR) -> np.ndarray:
    """A start near flow-compensated regulation (so that a run settles in a fraction of a
    second): the outlet at ``load_pressure + margin``, the control chamber at the balance
    (7), the piston at ``displacement`` (D / D_max), the FC on its supply edge."""
    y = np.zeros(N_STATES)
    y[Y_PS] = load_pressure + margin
    y[Y_XC] = (1.0 - displacement) * p[X_C_MAX]
    y[Y_PC] = y[Y_PF] = balance(y[Y_XC], y[Y_PS], p)
    y[Y_XF] = p[FC_XP]
    return y


# the Jacobian's forward-difference steps per state (a pressure by 1 kPa, a position by
# 0.1 um, a velocity by 10 um/s): scipy's own steps scale with |y| and, on a spool at rest
# (v ~ 1e-9 m/s), drowned in rounding; Radau's Newton then failed and its steps fell to
# 1e-9 s (a saturated pump: 262 s for 1 s, 3.6 s with these)
FD_STEPS = np.array([1e3, 1e3, 1e3, 1e-7, 1e-5, 1e-7, 1e-5, 1e-7, 1e-5])


def radau(f, y0: np.ndarray, t_end: float, dt_out: float, rtol: float, atol: np.ndarray,
          steps: np.ndarray, what: str):
    """scipy's Radau on ``f(t, y)`` with the Jacobian by forward differences on ``steps``,
    output every ``dt_out``; a failure raises, naming ``what`` and where."""
    from scipy.integrate import solve_ivp

    def jac(t, y):
        f0 = f(t, y)
        j = np.empty((y.size, y.size))
        for k in range(y.size):
            yk = y.copy()
            yk[k] += steps[k]
            j[:, k] = (f(t, yk) - f0) / steps[k]
        return j

    t_out = np.arange(0.0, t_end + 0.5 * dt_out, dt_out)
    sol = solve_ivp(f, (0.0, t_out[-1]), y0, method="Radau", t_eval=t_out, rtol=rtol, atol=atol,
                    max_step=2e-3, jac=jac)
    if not sol.success:
        raise RuntimeError(f"{what}: the integration failed at t = {sol.t[-1]:.4f} s: {sol.message}")
    return sol


def simulate(p: np.ndarray, inputs, t_end: float, y0: np.ndarray | None = None, dt_out: float = 1e-3,
             rtol: float = 1e-6, atol: np.ndarray | None = None) -> Run:
    """Integrate the stand from ``y0`` (default :func:`rest_state`) to ``t_end`` [s] with
    scipy's Radau; ``inputs(t)`` gives (load orifice area [m^2], load pressure [Pa], shaft
    speed [rad/s]). Output every ``dt_out`` [s]."""
    y0 = rest_state(p) if y0 is None else np.asarray(y0, dtype=float)
    if atol is None:   # per state: 1 Pa, 1 um, 1 um/s
        atol = np.array([1.0, 1.0, 1.0, 1e-7, 1e-6, 1e-7, 1e-6, 1e-7, 1e-6])
    scratch = np.zeros(len(FLOWS))

    def f(t, y):
        dy = np.empty(N_STATES)
        rhs(y, np.asarray(inputs(t), dtype=np.float64), p, dy, scratch)
        return dy

    sol = radau(f, y0, t_end, dt_out, rtol, atol, FD_STEPS, "the LS pump")
    u = np.array([inputs(t) for t in sol.t], dtype=np.float64)
    q = np.empty((sol.t.size, len(FLOWS)))
    for k in range(sol.t.size):
        flows(sol.y[:, k], u[k], p, q[k])
    return Run(t=sol.t, y={name: sol.y[i] for i, (name, _unit) in enumerate(STATES)},
               q={name: q[:, i] for i, name in enumerate(FLOWS)},
               u={name: u[:, i] for i, name in enumerate(INPUTS)})
