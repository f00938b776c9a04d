"""Fixed-output-step stiff solver of the drive train, compiled with numba.

The method of the EP bench's solver (:mod:`hydraulics_sim.plants.ep_bench.solver`), in its
plain form: each output step is covered by substeps of Verwer's two-stage L-stable
Rosenbrock-W method ROS2 (gamma = 1 + 1/sqrt(2); Verwer, Spee, Blom, Hundsdorfer, SIAM J.
Sci. Comput. 20 (1999) 1456-1480), which keeps order 2 with an approximate Jacobian: the
finite-difference Jacobian is formed once per output step (and after a stop is reached),
the substeps reuse it. The embedded first-order solution gives the error estimate; a
substep whose scaled error exceeds 1 is halved (down to ``dt / 2**MAX_HALVINGS``), the next
may double. Inputs are held over an output step. After each substep the limit stops are
enforced (seed 002 Remark 1, :func:`model.project`). Deterministic: the same inputs give
bit-identical results.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hydraulics_sim.compiled import ALLOCATING, JIT
from hydraulics_sim.plants.drive_train import model
from hydraulics_sim.plants.drive_train.layout import N_STATES, TRAIN_AT, UNIT_1, UNIT_2
from hydraulics_sim.plants.ep_bench import model as ep_bench
from hydraulics_sim.plants.ep_bench.solver import _lu_factor, embedded_error

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
MAX_HALVINGS = 12
DEFAULT_RTOL = 1.0e-3
DEFAULT_ATOL = 1.0e-3 * model.STATE_SCALE


@nb.njit(**JIT)
def _lu_solve(a, piv, b):
    """``b`` <- the solution of ``A x = b`` from :func:`ep_bench.solver._lu_factor`'s
    factors (row swaps in ``piv``, U's diagonal stored as its reciprocal)."""
    n = a.shape[0]
    for k in range(n):   # the row swaps first: the factor swapped whole rows, L's included
        m = piv[k]
        if m != k:
            b[k], b[m] = b[m], b[k]
    for k in range(n):
        for r in range(k + 1, n):
            b[r] -= a[r, k] * b[k]
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for c in range(k + 1, n):
            acc -= a[k, c] * b[c]
        b[k] = acc * a[k, k]


@nb.njit(**ALLOCATING)
def workspace():
    """Scratch of :func:`step`: ``(work, jac, w, piv)``."""
    return np.zeros((7, N_STATES)), np.empty((N_STATES, N_STATES)), np.empty((N_STATES, N_STATES)), \
        np.empty(N_STATES, dtype=np.int64)


@nb.njit(**JIT)
def _factor(jac, w, piv, h):
    gh = GAMMA * h
    n = jac.shape[0]
    for r in range(n):
        for c in range(n):
            w[r, c] = -gh * jac[r, c]
        w[r, r] += 1.0
    _lu_factor(w, piv)


@nb.njit(inline="always", **JIT)   # inlined in each plant's step: a call cost ~5 % of the excavator's
def stage_one(y, f0, k1, ytmp, w, piv, h):
    """ROS2's first stage: ``k1`` = (I - gamma h J)^-1 f(y) from ``w``'s factors
    (:func:`_factor`), and ``ytmp`` = y + h k1, where the caller evaluates f for the second."""
    n = y.shape[0]
    for k in range(n):
        k1[k] = f0[k]
    _lu_solve(w, piv, k1)
    for k in range(n):
        ytmp[k] = y[k] + h * k1[k]


@nb.njit(inline="always", **JIT)
def stage_two(y, k1, k2, ftmp, err, w, piv, h, atol, rtol):
    """ROS2's second stage from ``ftmp`` = f(y + h k1): ``k2``, then the new solution and
    its error test (:func:`ep_bench.solver.embedded_error`: ``(too_large, small)``)."""
    n = y.shape[0]
    for k in range(n):
        k2[k] = ftmp[k] - 2.0 * k1[k]
    _lu_solve(w, piv, k2)
    return embedded_error(y, k1, k2, err, h, atol, rtol)


@nb.njit(**JIT)
def step(t, y, u, p, dt, h_try, atol, rtol, work, jac, w, piv):
    """Advance ``y`` in place from ``t`` to ``t + dt`` under the held input ``u``. Returns
    ``(h_next, substeps, rejected)``."""
    n = y.shape[0]
    f0, k1, k2, ytmp, ftmp, err = work[0], work[1], work[2], work[3], work[4], work[5]
    model.rhs(t, y, u, p, f0)
    model.jacobian(t, y, u, p, f0, jac, ytmp, ftmp)
    h_prop = min(h_try, dt)
    h_min = dt / 2.0 ** MAX_HALVINGS
    factored = -1.0
    remaining = dt
    tt = t
    substeps = 0
    rejected = 0
    stale = False
    while remaining > 1e-15 * dt:
        if stale:
            model.rhs(tt, y, u, p, f0)
            stale = False
        h = min(h_prop, remaining)
        if factored != h:
            _factor(jac, w, piv, h)
            factored = h
        stage_one(y, f0, k1, ytmp, w, piv, h)
        model.rhs(tt + h, ytmp, u, p, ftmp)
        too_large, small = stage_two(y, k1, k2, ftmp, err, w, piv, h, atol, rtol)
        if too_large and h > h_min:
            h_prop *= 0.5
            while h_prop >= h:
                h_prop *= 0.5
            rejected += 1
            continue
        hit = False
        for k in range(model.STOP_PAIRS.shape[0]):   # a stop reached: the Jacobian anew
            lo, hi = model.stop_bounds(p, k)
            x = err[model.STOP_PAIRS[k, 0]]
            if (x > hi or x < lo) and not (y[model.STOP_PAIRS[k, 0]] >= hi or y[model.STOP_PAIRS[k, 0]] <= lo):
                hit = True
        for k in range(n):
            y[k] = err[k]
        model.project(y, p)
        stale = True
        if hit:
            model.rhs(tt + h, y, u, p, f0)
            stale = False
            model.jacobian(tt + h, y, u, p, f0, jac, ytmp, ftmp)
            factored = -1.0
        tt += h
        remaining -= h
        substeps += 1
        if small and h == h_prop:
            h_prop = min(2.0 * h_prop, dt)
    return h_prop, substeps, rejected


@nb.njit(**ALLOCATING)
def simulate(y0, inputs, p, dt, atol, rtol, out_y, out):
    """Run ``inputs`` (T, n_inputs) from ``y0``, one output step of ``dt`` per row: the
    states to ``out_y`` (T, n), :func:`model.outputs` to ``out`` (T, N_OUTPUTS). Returns
    the substeps taken."""
    if y0.shape[0] != N_STATES or out_y.shape[0] != inputs.shape[0] or out.shape[0] != inputs.shape[0]:
        raise ValueError("drive_train.solver.simulate: y0 (n,), out_y (T, n), out (T, N_OUTPUTS)")
    y = y0.copy()
    work, jac, w, piv = workspace()
    scratch = np.empty(N_STATES)
    h = dt
    total = 0
    for k in range(inputs.shape[0]):
        h, substeps, _rejected = step(k * dt, y, inputs[k], p, dt, h, atol, rtol, work, jac, w, piv)
        total += substeps
        out_y[k] = y
        model.outputs(y, inputs[k], p, out[k], scratch)
    return total


@nb.njit(parallel=True, **ALLOCATING)
def simulate_batch(y0, inputs, params, dt, atol, rtol, out):
    """Parameter sets ``params`` (B, N_PARAMS) on the same ``inputs`` (T, n_inputs) from
    ``y0`` (B, n), in parallel over the batch: :func:`model.outputs` after each step to
    ``out`` (B, T, >= N_OUTPUTS). Each set's unit blocks are derived first
    (``ep_bench.model.derive``: a recalibrated density or angle moves its derived slots)."""
    for b in nb.prange(params.shape[0]):
        p = params[b].copy()
        ep_bench.derive(p[UNIT_1:UNIT_2])
        ep_bench.derive(p[UNIT_2:TRAIN_AT])
        y = y0[b].copy()
        work, jac, w, piv = workspace()
        scratch = np.empty(N_STATES)
        h = dt
        for k in range(inputs.shape[0]):
            h, _substeps, _rejected = step(k * dt, y, inputs[k], p, dt, h, atol, rtol, work, jac, w, piv)
            model.outputs(y, inputs[k], p, out[b, k], scratch)
