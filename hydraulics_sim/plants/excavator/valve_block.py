"""Seed 000's valve block and cylinders on the load-sensing pump: three sections (boom, arm,
bucket), each a closed-centre proportional directional valve with an ideal pressure
compensator ahead of its meter-in edge (the paper: "valve blocks and pressure compensated
flow control valves with ideal characteristics"), driving a double-acting cylinder; the LS
pressure is the highest working-port pressure of the open sections (the paper: "the
pressures across all actuator ports have been compared to provide the maximum load at any
instant"; the shuttle network), vented to tank when every section is closed.

Equations (seed 000 numbers; SI units):

- meter-in, (2) behind an ideal compensator: Q = Cd(lambda) A_v |u| sqrt(2 dp / rho) with
  dp = min(dp_comp, p_s - p_port), and no flow back from the port (the section's load-holding
  check valve): as long as the pump's margin exceeds dp_comp the flow depends on the opening
  alone, not on the load;
- meter-out, (2): the same spool's return edge, from the other chamber to tank;
- each cylinder chamber, (1): dp/dt = beta / V (Q - dV/dt), V the dead volume plus the
  swept one; internal leakage across the piston laminar, (3) lumped as C_li (p_A - p_B);
- the rod, (4): m a = p_A A_A - p_B A_B - b v + F_ext, with the stroke's ends as stiff
  contacts. ``F_ext`` is an input here (the load a link puts on the rod); the 2D links of
  the excavator that will supply it are issue 27's next piece.

State layout: the pump's 9 states (``pump.STATES``), then per section (boom, arm, bucket)
rod position [m] (0 retracted), rod velocity [m/s], p_A [Pa] (piston side), p_B [Pa] (rod side).
Inputs: the three valve commands u in [-1, 1] (+: extend, P->A and B->T), the three
external rod forces [N] (+: pushing the rod out), the shaft speed [rad/s].
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from hydraulics_sim.compiled import JIT
from hydraulics_sim.plants.excavator import pump
from hydraulics_sim.plants.excavator.layout import N_STATES as N_PUMP

SECTIONS = ("boom", "arm", "bucket")
N_SECTIONS = len(SECTIONS)
SECTION_STATES = (("rod_position", "m"), ("rod_velocity", "m/s"), ("piston_pressure", "Pa"),
                  ("rod_pressure", "Pa"))
N_SECTION_STATES = len(SECTION_STATES)
N_STATES = N_PUMP + N_SECTIONS * N_SECTION_STATES
STATE_NAMES = tuple(name for name, _unit in pump.STATES) + tuple(
    f"{section}_{name}" for section in SECTIONS for name, _unit in SECTION_STATES)

# the per-section parameter rows of ``c`` (a (3, N_CYL) array)
CYLINDER = (("piston_area", "m^2"), ("rod_side_area", "m^2"), ("stroke", "m"),
            ("piston_dead_volume", "m^3"), ("rod_dead_volume", "m^3"), ("moving_mass", "kg"),
            ("viscous_friction", "N*s/m"), ("internal_leakage", "m^3/(s*Pa)"),
            ("valve_area", "m^2"),          # the meter-in and meter-out edges at full opening
            ("compensator_dp", "Pa"))       # the section compensator's set pressure drop
N_CYL = len(CYLINDER)
A_A, A_B, STROKE, V_A0, V_B0, MASS, B_VISC, C_LI, A_VALVE, DP_COMP = range(N_CYL)

U_VALVE, U_FORCE, U_OMEGA = 0, 3, 6
MAKE_UP_AREA = 2.0e-5   # each chamber's anti-cavitation check valve at full opening [m^2]
VAPOUR_PRESSURE = -0.99e5   # gauge [Pa]
N_INPUTS = 7


@nb.njit(**JIT)
def section_flows(p_s, pa, pb, u, c, k, p):
    """(meter-in flow [m^3/s] from the pump, chamber A's inflow, chamber B's inflow, the
    working-port pressure the section senses [Pa]; tank's when closed) of one section."""
    area = c[k, A_VALVE] * min(1.0, abs(u))
    if area <= 0.0:
        return 0.0, 0.0, 0.0, p[pump.P_T]
    port, other = (pa, pb) if u > 0.0 else (pb, pa)
    q_in = 0.0
    if p_s > port:   # the load-holding check: never from the port back to the pump
        q_in = pump.orifice(area, min(c[k, DP_COMP], p_s - port), p)
    q_out = pump.orifice(area, other - p[pump.P_T], p)
    if u > 0.0:
        return q_in, q_in, -q_out, port
    return q_in, -q_out, q_in, port


@nb.njit(**JIT)
def chamber_bulk_modulus(pressure, p):
    """beta [Pa] of (1) in a cylinder chamber: the oil's above tank pressure, falling
    linearly to 1e-3 of it at vapour pressure (-0.99 bar gauge) as the dissolved air comes
    out: a chamber that an overrunning load empties faster than oil comes in stays above
    vacuum (with beta constant the arm's piston side fell to -14 bar gauge)."""
    if pressure >= p[pump.P_T]:
        return pump.bulk_modulus(pressure, p)   # (entrained air, when that effect is on)
    return pump.bulk_modulus(p[pump.P_T], p) * max(1e-3, (pressure - VAPOUR_PRESSURE) / (p[pump.P_T] - VAPOUR_PRESSURE))


@nb.njit(**JIT)
def make_up(pressure, p):
    """The section's anti-cavitation check valve from tank into a chamber whose pressure
    falls below tank pressure (without it, a trapped chamber of a swinging link went to
    -9 bar gauge: below vacuum) [m^3/s]."""
    if pressure >= p[pump.P_T]:
        return 0.0
    return pump.orifice(MAKE_UP_AREA, p[pump.P_T] - pressure, p)


@nb.njit(**JIT)
def rhs(y, u, p, c, dy, q):
    """dy/dt of the pump, valve block and cylinders; ``q`` (N_PUMP_FLOWS + 3 floats): the pump's flows
    (``pump.pump_flows``) and the sections' meter-in flows. Returns the LS pressure [Pa]."""
    p_s = y[pump.Y_PS]
    pump.pump_flows(y, u[U_OMEGA], p, q)
    p_ls = p[pump.P_T]
    q_load = 0.0
    for k in range(N_SECTIONS):
        o = N_PUMP + k * N_SECTION_STATES
        x, v, pa, pb = y[o], y[o + 1], y[o + 2], y[o + 3]
        q_in, q_a, q_b, sensed = section_flows(p_s, pa, pb, u[U_VALVE + k], c, k, p)
        q_a += make_up(pa, p)
        q_b += make_up(pb, p)
        q[pump.N_PUMP_FLOWS + k] = q_in
        q_load += q_in
        p_ls = max(p_ls, sensed)          # the shuttle network
        leak = c[k, C_LI] * (pa - pb)
        dy[o] = v
        f = pa * c[k, A_A] - pb * c[k, A_B] - c[k, B_VISC] * v + u[U_FORCE + k] \
            + pump.end_stops(x, v, 0.0, c[k, STROKE], p)
        dy[o + 1] = f / c[k, MASS]
        dy[o + 2] = chamber_bulk_modulus(pa, p) / (c[k, V_A0] + c[k, A_A] * x) * (q_a - c[k, A_A] * v - leak)
        dy[o + 3] = chamber_bulk_modulus(pb, p) / (c[k, V_B0] + c[k, A_B] * (c[k, STROKE] - x)) \
            * (q_b + c[k, A_B] * v + leak)
    pump.pump_part(y, p_ls, q_load, p, dy, q)
    return p_ls


@dataclass(frozen=True)
class Cylinder:
    """One section's cylinder and valve (a 20-ton class excavator's, chosen: the seed gives
    none). Bores and rods of the usual sizes; the boom's two cylinders as one of twice the
    area; masses the rod's share of its link's inertia (the 2D links will replace them)."""

    bore: float
    rod: float
    stroke: float
    count: int = 1
    moving_mass: float = 500.0
    valve_area: float = 2.0e-5       # ~50 l/min at the compensator's 12 bar, full opening
    compensator_dp: float = 12.0e5   # below the pump's margin (about 17 bar)


DEFAULT_CYLINDERS = {
    "boom": Cylinder(bore=0.120, rod=0.085, stroke=1.2, count=2, moving_mass=2000.0),
    "arm": Cylinder(bore=0.140, rod=0.100, stroke=1.5, moving_mass=1000.0),
    "bucket": Cylinder(bore=0.120, rod=0.085, stroke=1.0, moving_mass=500.0),
}


def cylinder_parameters(cylinders: dict[str, Cylinder] | None = None) -> np.ndarray:
    """The (3, N_CYL) parameter array of the three sections."""
    cylinders = cylinders or DEFAULT_CYLINDERS
    c = np.zeros((N_SECTIONS, N_CYL))
    for k, name in enumerate(SECTIONS):
        cyl = cylinders[name]
        a_a = cyl.count * math.pi * cyl.bore ** 2 / 4.0
        a_b = cyl.count * math.pi * (cyl.bore ** 2 - cyl.rod ** 2) / 4.0
        c[k] = (a_a, a_b, cyl.stroke, 0.05 * a_a * cyl.stroke + 0.5e-3, 0.05 * a_b * cyl.stroke + 0.5e-3,
                cyl.moving_mass, 2.0e4 * cyl.count, 1.0e-13 * cyl.count, cyl.valve_area, cyl.compensator_dp)
    return c


@dataclass
class Run:
    t: np.ndarray
    y: dict
    meter_in: np.ndarray     # (T, 3) [m^3/s]
    ls_pressure: np.ndarray  # (T,) [Pa]


def simulate(p: np.ndarray, c: np.ndarray, inputs, t_end: float, y0: np.ndarray, dt_out: float = 1e-3,
             rtol: float = 1e-6) -> Run:
    """scipy's Radau from ``y0`` to ``t_end`` [s]; ``inputs(t)``: the 7 inputs (see the
    module docstring). The Jacobian by forward differences on fixed per-state steps (the
    pump's reason, ``pump.simulate``)."""
    q = np.zeros(pump.N_PUMP_FLOWS + N_SECTIONS)
    steps = np.concatenate([pump.FD_STEPS, [1e-6, 1e-5, 1e3, 1e3] * N_SECTIONS])
    atol = np.array([1.0, 1.0, 1.0, 1e-7, 1e-6, 1e-7, 1e-6, 1e-7, 1e-6, *([1e-7, 1e-6, 1.0, 1.0] * N_SECTIONS)])

    def f(t, y):
        dy = np.empty(N_STATES)
        rhs(y, np.asarray(inputs(t), dtype=np.float64), p, c, dy, q)
        return dy

    sol = pump.radau(f, y0, t_end, dt_out, rtol, atol, steps, "the valve block")
    meter_in = np.empty((sol.t.size, N_SECTIONS))
    ls = np.empty(sol.t.size)
    dy = np.empty(N_STATES)
    for i in range(sol.t.size):
        ls[i] = rhs(sol.y[:, i], np.asarray(inputs(sol.t[i]), dtype=np.float64), p, c, dy, q)
        meter_in[i] = q[pump.N_PUMP_FLOWS:]
    return Run(t=sol.t, y=dict(zip(STATE_NAMES, sol.y)), meter_in=meter_in, ls_pressure=ls)


def initial_state(p: np.ndarray, c: np.ndarray, rods: tuple[float, float, float], forces: tuple[float, float, float],
                  standby: float = 20.0e5) -> np.ndarray:
    """The pump at standby pressure near its minimum angle, each rod at rest at ``rods``
    (fraction of stroke) with its chambers at a pressure that holds ``forces`` [N]: the
    loaded side at what the force needs, the other at tank."""
    y = np.zeros(N_STATES)
    y[:N_PUMP] = pump.regulating_state(p, 0.0, displacement=0.05, margin=standby)
    for k in range(N_SECTIONS):
        o = N_PUMP + k * N_SECTION_STATES
        row = c[k]
        y[o] = rods[k] * row[STROKE]
        if forces[k] <= 0.0:   # the force pulls the rod in: chamber A carries it
            y[o + 2] = -forces[k] / row[A_A]
        else:
            y[o + 3] = forces[k] / row[A_B]
    return y
