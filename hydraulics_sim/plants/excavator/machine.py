"""Seed 000's whole excavator: the load-sensing pump (``pump``), the valve block with its
compensated sections (``valve_block.section_flows``), the three cylinders and the front's
three links (``links``), with gravity and the soil; the Table 2 duty cycle.

State layout: the pump's 9 states, the joint angles q (3) [rad], their rates (3) [rad/s],
the piston-side pressures p_A (3) [Pa] and the rod-side p_B (3) [Pa], and the LS pressure
at the FC [Pa] (the ``ls_line_delay`` effect: the line from the shuttle network as a
first-order lag, dp/dt = (p_shuttle - p) / tau; with tau = 0 the FC sees the shuttle's
pressure itself and this state rests). Each cylinder's rod
position is l_k(q) minus its retracted length (``links.cylinders``), its speed
(dl_k/dq) q'; its force p_A A_A - p_B A_B - b l_k' (plus the stroke's end contacts)
drives the joints through (dl/dq)^T (virtual work). Inputs: the three valve commands
(boom, arm, bucket) in [-1, 1] (+: extend) and the shaft speed [rad/s].
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from hydraulics_sim.compiled import ALLOCATING, JIT
from hydraulics_sim.plants.excavator import links, pump
from hydraulics_sim.plants.excavator import valve_block as vb
from hydraulics_sim.plants.excavator.layout import N_STATES as N_PUMP

Q0, DQ0, PA0, PB0, LS0 = N_PUMP, N_PUMP + 3, N_PUMP + 6, N_PUMP + 9, N_PUMP + 12
N_STATES = N_PUMP + 13
STATE_NAMES = tuple(name for name, _unit in pump.STATES) + tuple(
    f"{part}_{s}" for part in ("angle", "rate", "piston_pressure", "rod_pressure") for s in vb.SECTIONS) + (
    "fc_ls_pressure",)
U_OMEGA = 3
N_INPUTS = 4
OUT_LS, OUT_FORCE, OUT_ROD, OUT_SOIL = 0, 1, 4, 7   # what ``rhs`` writes into ``out``
N_OUT = 8


@nb.njit(**ALLOCATING)
def workspace():
    """The scratch :func:`rhs` needs: (lengths, tau, ddq) rows, dl/dq, the links' own."""
    return np.empty((3, 3)), np.empty((3, 3)), np.empty((5, 4))


@nb.njit(**JIT)
def rhs(y, u, p, c, g, dy, q, out, work):
    """dy/dt of the machine; ``q`` (N_PUMP_FLOWS + 3): the pump's flows and the sections' meter-in
    flows; ``out`` (8): the LS pressure [Pa], the cylinder forces (3) [N], the rod
    positions (3) [m], the soil force [N]; ``work``: :func:`workspace`. Allocates nothing."""
    vectors, dl, acc = work
    lengths, tau, ddq = vectors[0], vectors[1], vectors[2]
    links.cylinders(y[Q0:Q0 + 3], g, lengths, dl)
    pump.pump_flows(y, u[U_OMEGA], p, q)
    p_s = y[pump.Y_PS]
    p_ls = p[pump.P_T]
    q_load = 0.0
    for j in range(3):
        tau[j] = 0.0
    for k in range(3):
        x = lengths[k] - g[links.CYL_MIN + k]
        v = dl[k, 0] * y[DQ0] + dl[k, 1] * y[DQ0 + 1] + dl[k, 2] * y[DQ0 + 2]
        pa, pb = y[PA0 + k], y[PB0 + k]
        q_in, q_a, q_b, sensed = vb.section_flows(p_s, pa, pb, u[k], c, k, p)
        q_a += vb.make_up(pa, p)
        q_b += vb.make_up(pb, p)
        q[pump.N_PUMP_FLOWS + k] = q_in
        q_load += q_in
        p_ls = max(p_ls, sensed)          # the shuttle network
        leak = c[k, vb.C_LI] * (pa - pb)
        force = pa * c[k, vb.A_A] - pb * c[k, vb.A_B] - c[k, vb.B_VISC] * v \
            + pump.end_stops(x, v, 0.0, c[k, vb.STROKE], p)
        for j in range(3):
            tau[j] += dl[k, j] * force
        dy[PA0 + k] = vb.chamber_bulk_modulus(pa, p) / (c[k, vb.V_A0] + c[k, vb.A_A] * x) \
            * (q_a - c[k, vb.A_A] * v - leak)
        dy[PB0 + k] = vb.chamber_bulk_modulus(pb, p) / (c[k, vb.V_B0] + c[k, vb.A_B] * (c[k, vb.STROKE] - x)) \
            * (q_b + c[k, vb.A_B] * v + leak)
        out[OUT_FORCE + k] = force
        out[OUT_ROD + k] = x
    out[OUT_SOIL] = links.soil_torques(y[Q0:Q0 + 3], y[DQ0:DQ0 + 3], g, tau)
    links.accelerations(y[Q0:Q0 + 3], y[DQ0:DQ0 + 3], tau, g, ddq, acc)
    for j in range(3):
        dy[Q0 + j] = y[DQ0 + j]
        dy[DQ0 + j] = ddq[j]
    out[OUT_LS] = p_ls
    if p[pump.TAU_LS] > 0.0:   # the ls_line_delay effect: the FC sees the line's end
        dy[LS0] = (p_ls - y[LS0]) / p[pump.TAU_LS]
        p_ls = y[LS0]
    else:
        dy[LS0] = 0.0
    pump.pump_part(y, p_ls, q_load, p, dy, q)


SENSORS = ("pump_pressure", "ls_pressure", "swash_angle",
           *(f"{s}_pressure_{side}" for s in vb.SECTIONS for side in ("a", "b")),
           *(f"{s}_rod_position" for s in vb.SECTIONS))


@nb.njit(**JIT)
def sensor_values(y, out, p, values):
    """:data:`SENSORS` into ``values`` from the state ``y`` and :func:`rhs`'s outputs
    ``out``: the pump and LS pressures [Pa], the swash angle [rad] (the ideal pump's law:
    tan(alpha) proportional to the displacement), each cylinder's chamber pressures [Pa]
    and its rod position [m]."""
    values[0] = y[pump.Y_PS]
    values[1] = out[OUT_LS]
    fraction = min(max(1.0 - y[pump.Y_XC] / p[pump.X_C_MAX], 0.0), 1.0)
    values[2] = math.atan(fraction * math.tan(p[pump.ALPHA_MAX]))
    for k in range(3):
        values[3 + 2 * k] = y[PA0 + k]
        values[4 + 2 * k] = y[PB0 + k]
        values[9 + k] = out[OUT_ROD + k]


def duty_cycle(t: float) -> tuple[float, float, float]:
    """The paper's Table 2: the boom, arm and bucket valve openings (fractions, + extend,
    - retract) at time ``t`` [s] of the 13 s cycle."""
    def ramp(t0, t1, a, b):
        return a + (b - a) * (t - t0) / (t1 - t0)

    boom = -ramp(0.0, 2.0, 0.0, 0.3) if t < 2.0 else (ramp(7.0, 10.0, 0.0, 0.3) if 7.0 <= t < 10.0 else 0.0)
    arm = ramp(2.5, 7.5, 1.0, 0.5) if 2.5 <= t < 7.5 else (-ramp(7.5, 10.0, 0.0, 0.5) if 7.5 <= t < 10.0 else 0.0)
    bucket = 1.0 if 2.5 <= t < 7.5 else (-ramp(10.0, 13.0, 0.0, 0.5) if 10.0 <= t <= 13.0 else 0.0)
    return boom, arm, bucket


@dataclass
class Run:
    t: np.ndarray
    y: dict
    meter_in: np.ndarray   # (T, 3) [m^3/s]
    out: np.ndarray        # (T, N_OUT): see OUT_*
    u: np.ndarray          # (T, N_INPUTS): the inputs each row's outputs were computed with


START_ANGLES = (math.radians(20.0), math.radians(-100.0), math.radians(-50.0))   # chosen: the paper's Fig. 21 is lost


def hold_state(p: np.ndarray, c: np.ndarray, g: np.ndarray, angles=START_ANGLES, standby: float = 20.0e5) -> np.ndarray:
    """The machine at rest at ``angles``: each cylinder's loaded chamber at the pressure that
    holds the front against gravity (the joint torques G(q) through (dl/dq)^T, solved
    for the three forces), the other at tank; the pump at standby."""
    y = np.zeros(N_STATES)
    y[:N_PUMP] = pump.regulating_state(p, 0.0, displacement=0.05, margin=standby)
    q = np.array(angles, dtype=float)
    y[Q0:Q0 + 3] = q
    lengths, dl = np.empty(3), np.empty((3, 3))
    links.cylinders(q, g, lengths, dl)
    ddq, tau = np.empty(3), np.zeros(3)
    # G(q): the torques that give zero acceleration at rest, by linearity of q'' in tau
    links.accelerations(q, np.zeros(3), tau, g, ddq, links.workspace())
    m = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1.0
        a = np.empty(3)
        links.accelerations(q, np.zeros(3), e, g, a, links.workspace())
        m[:, j] = a - ddq
    gravity_torque = np.linalg.solve(m, -ddq)
    forces = np.linalg.solve(dl.T, gravity_torque)
    for k in range(3):
        if forces[k] >= 0.0:
            y[PA0 + k] = forces[k] / c[k, vb.A_A]
        else:
            y[PB0 + k] = -forces[k] / c[k, vb.A_B]
    return y


def simulate(p, c, g, t_end: float = 13.0, y0: np.ndarray | None = None, valves=duty_cycle,
             omega: float = 1000.0 * 2.0 * math.pi / 60.0, dt_out: float = 1e-3, method: str = "rosw",
             rtol: float | None = None) -> Run:
    """The machine through ``valves(t)`` (default: Table 2) from ``y0`` (default: held at
    rest at START_ANGLES), one row every ``dt_out`` from t = 0.

    ``method``: ``"rosw"``, the compiled fixed-output-step solver (:mod:`.solver`; the
    valves held over each output step at their value at its middle, rtol default 1e-3), or
    ``"radau"``, scipy's Radau on the continuous ``valves(t)`` (``pump.radau``, rtol
    default 1e-6; ~25 s for the 13 s cycle), the reference."""
    from hydraulics_sim.plants.excavator import solver

    y0 = hold_state(p, c, g) if y0 is None else np.asarray(y0, dtype=float)
    n = int(round(t_end / dt_out))
    t = np.arange(n + 1) * dt_out
    q = np.zeros(pump.N_PUMP_FLOWS + 3)
    out = np.zeros(N_OUT)
    work = workspace()
    dy = np.empty(N_STATES)
    if method == "rosw":
        u = np.array([[*valves(t[0]), omega]] + [[*valves(tk + 0.5 * dt_out), omega] for tk in t[:-1]])
        ys, flows, outs, _substeps, _rejected = solver.run(p, c, g, u[1:], y0, dt=dt_out,
                                                          rtol=solver.DEFAULT_RTOL if rtol is None else rtol)
        rhs(y0, u[0], p, c, g, dy, q, out, work)
        y = np.vstack([y0, ys])
        meter_in = np.vstack([q[pump.N_PUMP_FLOWS:], flows[:, pump.N_PUMP_FLOWS:]])
        outs = np.vstack([out, outs])
    elif method == "radau":
        atol = np.concatenate([[1.0, 1.0, 1.0, 1e-7, 1e-6, 1e-7, 1e-6, 1e-7, 1e-6], [1e-6] * 3, [1e-5] * 3,
                               [1.0] * 7])

        def f(tt, yy):
            d = np.empty(N_STATES)
            rhs(yy, np.array([*valves(tt), omega]), p, c, g, d, q, out, work)
            return d

        sol = pump.radau(f, y0, t[-1], dt_out, 1e-6 if rtol is None else rtol, atol, solver.FD_STEPS, "the excavator")
        y = sol.y.T
        u = np.array([[*valves(tk), omega] for tk in sol.t])
        meter_in = np.empty((sol.t.size, 3))
        outs = np.empty((sol.t.size, N_OUT))
        for i in range(sol.t.size):
            rhs(y[i], u[i], p, c, g, dy, q, out, work)
            meter_in[i] = q[pump.N_PUMP_FLOWS:]
            outs[i] = out
    else:
        raise ValueError(f"excavator.simulate: method {method!r} is not 'rosw' or 'radau'")
    return Run(t=t, y=dict(zip(STATE_NAMES, y.T)), meter_in=meter_in, out=outs, u=u)


def cylinder_parameters(front: links.Front | None = None) -> np.ndarray:
    """The sections' parameters with the strokes of ``front``'s geometry (the links carry
    the inertia: the sections' moving masses are not used here)."""
    front = front or links.Front()
    c = vb.cylinder_parameters()
    c[:, vb.STROKE] = front.strokes
    c[2, vb.A_VALVE] = 1.0e-5   # the bucket's section: ~25 l/min at full opening (its short direct stroke)
    return c
