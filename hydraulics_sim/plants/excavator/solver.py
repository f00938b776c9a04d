"""Fixed-output-step stiff solver of the whole excavator (:mod:`.machine`), compiled with numba.

The drive train's method (:mod:`hydraulics_sim.plants.drive_train.solver`): each output
step is covered by substeps of Verwer's two-stage L-stable Rosenbrock-W method ROS2
(gamma = 1 + 1/sqrt(2); Verwer, Spee, Blom, Hundsdorfer, SIAM J. Sci. Comput. 20 (1999)
1456-1480), order 2 with an approximate Jacobian. The embedded first-order solution gives
the error estimate; a substep whose scaled error exceeds 1 is halved (down to
``dt / 2**MAX_HALVINGS``), the next may double. Inputs are held over an output step.

What differs from the drive train:

- the Jacobian is by forward differences on fixed per-state steps (``FD_STEPS``: a
  pressure by 1 kPa, a position by 0.1 um, a velocity by 10 um/s; steps that scale with
  |y| drown in rounding on a spool at rest, :data:`pump.FD_STEPS`);
- the end stops are Kelvin-Voigt contacts in the right-hand side (no projection). A
  contact that opens or closes, or a spool that sticks or breaks free, changes the
  Jacobian's columns of those states; the Jacobian is kept for ``JACOBIAN_STEPS`` output
  steps, but the first rejected substep of an output step renews those columns (6 of
  21), and only a second one halves the step. (Renewing all 21 columns instead, or
  keeping the Jacobian 30 steps: 12-19x real time, and some runs left the reference by
  up to 0.9 % of the arm's angle range: the stick-slip makes the trajectory sensitive.)

Measured on Table 2 (13 s, 1 ms output, against scipy's Radau at rtol 1e-6): ~17x real
time on one core; the pump pressure within 0.3 % of its range (NRMSE), the cylinder
pressures within 0.2 %, the joint angles within 0.02 %. The spools' stick-slip is what
sets the substeps (without the static and Coulomb friction: 56x).

Deterministic: the same inputs give bit-identical results.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from hydraulics_sim.compiled import ALLOCATING, JIT
from hydraulics_sim.plants.drive_train.solver import _factor, stage_one, stage_two
from hydraulics_sim.plants.excavator import links, machine, pump
from hydraulics_sim.plants.excavator import valve_block as vb
from hydraulics_sim.plants.excavator.machine import N_OUT, N_STATES

MAX_HALVINGS = 14
# the columns a rejection renews: the control piston's and the spools' states (friction, stops)
HOT = np.arange(3, 9)
ALL = np.arange(N_STATES)
JACOBIAN_STEPS = 10   # output steps a Jacobian is kept (a rejection renews it sooner)
  # output steps a Jacobian is kept (a rejection renews it sooner)
DEFAULT_RTOL = 1.0e-3
# per state, what an error of 1 is against: 100 Pa in a pressure, 10 nm in a spool or piston
# position, 0.1 mm/s in its velocity (the spools stick and slip: 1 um/s took 3x the
# substeps for 0.1 % of range in the pressures), 1 urad and 10 urad/s in a joint
DEFAULT_ATOL = np.concatenate([[1e2, 1e2, 1e2, 1e-8, 1e-4, 1e-8, 1e-4, 1e-8, 1e-4],
                               [1e-6] * 3, [1e-5] * 3, [1e2] * 7])
FD_STEPS = np.concatenate([pump.FD_STEPS, [1e-6] * 3, [1e-5] * 3, [1e3] * 7])
N_FLOWS = pump.N_PUMP_FLOWS + 3


class Workspace:
    """The scratch of :func:`step` (allocated once per plant)."""

    def __init__(self) -> None:
        self.vectors, self.jac, self.w, self.piv, self.q, self.out, self.model, _dy, _age = scratch()

    def args(self):
        return self.vectors, self.jac, self.w, self.piv, self.q, self.out, self.model


@nb.njit(**JIT)
def jacobian_columns(y, u, p, c, g, f0, jac, ytmp, ftmp, q, out, work, steps, columns):
    """Forward differences at ``f0 = rhs(y)`` on the per-state ``steps``: the Jacobian's
    ``columns`` into ``jac``, one rhs call each."""
    n = y.shape[0]
    for k in range(n):
        ytmp[k] = y[k]
    for j in columns:
        ytmp[j] = y[j] + steps[j]
        h = ytmp[j] - y[j]   # the step as represented
        machine.rhs(ytmp, u, p, c, g, ftmp, q, out, work)
        for k in range(n):
            jac[k, j] = (ftmp[k] - f0[k]) / h
        ytmp[j] = y[j]


@nb.njit(**JIT)
def jacobian(y, u, p, c, g, f0, jac, ytmp, ftmp, q, out, work, steps):
    """The whole forward-difference Jacobian (:func:`jacobian_columns`)."""
    jacobian_columns(y, u, p, c, g, f0, jac, ytmp, ftmp, q, out, work, steps, ALL)


@nb.njit(**JIT)
def step(y, u, p, c, g, dt, h_try, atol, rtol, steps, vectors, jac, w, piv, q, out, work, age):
    """Advance ``y`` in place by ``dt`` [s] under the held input ``u`` (machine.rhs's).
    Returns ``(h_next, substeps, rejected)``. ``q`` and ``out`` are left as scratch: call
    :func:`machine.rhs` at the new ``y`` for its flows and outputs.

    ``jac`` is kept from call to call; ``age[0]`` counts the output steps since it was
    formed (negative: none yet). It is formed anew every ``JACOBIAN_STEPS`` output steps.
    The first substep rejected in an output step with a Jacobian not formed at its state
    renews the ``HOT`` columns there and is tried again; a further rejection halves it."""
    n = y.shape[0]
    f0, k1, k2, ytmp, ftmp, err = vectors[0], vectors[1], vectors[2], vectors[3], vectors[4], vectors[5]
    machine.rhs(y, u, p, c, g, f0, q, out, work)
    fresh = age[0] < 0 or age[0] >= JACOBIAN_STEPS   # the Jacobian is the current state's
    if fresh:
        jacobian(y, u, p, c, g, f0, jac, ytmp, ftmp, q, out, work, steps)
        age[0] = 0
    renewed = False   # after a rejection, in this output step
    age[0] += 1
    h_prop = min(h_try, dt)
    h_min = dt / 2.0 ** MAX_HALVINGS
    factored = -1.0
    remaining = dt
    substeps = 0
    rejected = 0
    stale = False
    while remaining > 1e-15 * dt:
        if stale:
            machine.rhs(y, u, p, c, g, f0, q, out, work)
            stale = False
        h = min(h_prop, remaining)
        if factored != h:
            _factor(jac, w, piv, h)
            factored = h
        stage_one(y, f0, k1, ytmp, w, piv, h)
        machine.rhs(ytmp, u, p, c, g, ftmp, q, out, work)
        too_large, small = stage_two(y, k1, k2, ftmp, err, w, piv, h, atol, rtol)
        if too_large and h > h_min:
            rejected += 1
            if not (fresh or renewed):   # first the Jacobian anew (a spool stuck or freed, a contact made), then a shorter step
                jacobian_columns(y, u, p, c, g, f0, jac, ytmp, ftmp, q, out, work, steps, HOT)
                renewed = True
                fresh = True
                age[0] = 1   # (the other columns kept 10 more steps: their states are smooth)
                factored = -1.0
                continue
            h_prop *= 0.5
            while h_prop >= h:
                h_prop *= 0.5
            continue
        for k in range(n):
            y[k] = err[k]
        stale = True
        fresh = False
        remaining -= h
        substeps += 1
        if small and h == h_prop:
            h_prop = min(2.0 * h_prop, dt)
    return h_prop, substeps, rejected


@nb.njit(**ALLOCATING)
def scratch():
    """What :func:`step` works in: ``(vectors (6, n): f0 k1 k2 ytmp ftmp err, jac, w, piv,
    q (flows), out (machine.rhs's outputs), work (machine.workspace's), dy, age)``."""
    return (np.zeros((6, N_STATES)), np.empty((N_STATES, N_STATES)), np.empty((N_STATES, N_STATES)),
            np.empty(N_STATES, dtype=np.int64), np.zeros(N_FLOWS), np.zeros(N_OUT),
            machine.workspace(), np.empty(N_STATES),
            np.full(1, -1, dtype=np.int64))


@nb.njit(**ALLOCATING)
def simulate(y0, inputs, p, c, g, dt, atol, rtol, steps, out_y, out_flows, out):
    """Run ``inputs`` (T, machine.N_INPUTS) from ``y0``, one output step of ``dt`` per row:
    the states to ``out_y`` (T, n), the flows to ``out_flows`` (T, N_FLOWS) and
    :func:`machine.rhs`'s outputs to ``out`` (T, N_OUT), each at the step's end. Returns
    ``(substeps, rejected)`` in all."""
    if y0.shape[0] != N_STATES or out_y.shape[0] != inputs.shape[0] or out.shape[0] != inputs.shape[0] \
            or out_flows.shape[0] != inputs.shape[0]:
        raise ValueError("excavator.solver.simulate: y0 (n,), out_y (T, n), out_flows (T, N_FLOWS), out (T, N_OUT)")
    y = y0.copy()
    vectors, jac, w, piv, q, o, work, dy, age = scratch()
    h = dt
    substeps = 0
    rejected = 0
    for k in range(inputs.shape[0]):
        h, s, r = step(y, inputs[k], p, c, g, dt, h, atol, rtol, steps, vectors, jac, w, piv, q, o, work, age)
        substeps += s
        rejected += r
        out_y[k] = y
        machine.rhs(y, inputs[k], p, c, g, dy, q, o, work)
        out_flows[k] = q
        out[k] = o
    return substeps, rejected


# a flat parameter vector of the machine (one row per set in simulate_batch): the pump's
# (layout.PARAMETERS), the sections' (3 x valve_block.CYLINDER), the front's
# (links.N_GEOMETRY), the shaft speed [rad/s]
N_P = pump.N_PARAMS
N_C = 3 * vb.N_CYL
N_G = links.N_GEOMETRY
N_FLAT = N_P + N_C + N_G + 1


def flat(p: np.ndarray, c: np.ndarray, g: np.ndarray, shaft_speed: float) -> np.ndarray:
    return np.concatenate([p, c.ravel(), g, [shaft_speed]])


@nb.njit(parallel=True, **ALLOCATING)
def simulate_batch(y0, commands, params, dt, atol, rtol, steps, out):
    """Parameter sets ``params`` (B, N_FLAT) under the plant's commands ``commands`` (T, 4:
    the three openings and the enable, ``plant.COMMANDS``; disabled: every section
    closed) from ``y0`` (B, n), in parallel over the batch: :func:`machine.sensor_values`
    after each step into ``out`` (B, T, >= 12)."""
    for b in nb.prange(params.shape[0]):
        p = params[b, :N_P].copy()
        c = params[b, N_P:N_P + N_C].copy().reshape((3, vb.N_CYL))
        g = params[b, N_P + N_C:N_P + N_C + N_G].copy()
        y = y0[b].copy()
        vectors, jac, w, piv, q, o, work, dy, age = scratch()
        u = np.zeros(machine.N_INPUTS)
        u[machine.U_OMEGA] = params[b, N_FLAT - 1]
        values = np.empty(12)
        h = dt
        for k in range(commands.shape[0]):
            on = commands[k, 3] >= 0.5
            for j in range(3):
                x = commands[k, j]
                u[j] = min(max(x, -1.0), 1.0) if on and x == x else 0.0
            h, _s, _r = step(y, u, p, c, g, dt, max(h, dt / 64), atol, rtol, steps, vectors, jac, w, piv, q, o,
                             work, age)
            machine.rhs(y, u, p, c, g, dy, q, o, work)
            machine.sensor_values(y, o, p, values)
            for j in range(12):
                out[b, k, j] = values[j]


def run(p, c, g, inputs: np.ndarray, y0: np.ndarray, dt: float = 1e-3, rtol: float = DEFAULT_RTOL,
        atol: np.ndarray | None = None):
    """:func:`simulate` with its outputs allocated: ``(y (T, n), flows (T, N_FLOWS), out (T, N_OUT),
    substeps, rejected)``."""
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    n = inputs.shape[0]
    out_y, flows, out = np.empty((n, N_STATES)), np.empty((n, N_FLOWS)), np.empty((n, N_OUT))
    substeps, rejected = simulate(np.asarray(y0, dtype=np.float64), inputs, p, c, g, dt,
                                  DEFAULT_ATOL if atol is None else atol, rtol, FD_STEPS, out_y, flows, out)
    return out_y, flows, out, substeps, rejected
