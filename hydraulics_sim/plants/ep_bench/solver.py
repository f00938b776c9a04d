"""Fixed-output-step stiff solver for the bench model, compiled with numba.

Each output step (e.g. 1 ms) is covered by substeps of Verwer's two-stage
L-stable Rosenbrock-W method "ROS2" (gamma = 1 + 1/sqrt(2); Verwer, Spee,
Blom, Hundsdorfer, SIAM J. Sci. Comput. 20 (1999) 1456-1480). As a W-method it
keeps order 2 with an approximate Jacobian, so the finite-difference Jacobian
is formed at most once per output step (see needs_refresh) and reused by the
substeps. Two more liberties the W-method allows: the Jacobian's columns are
grouped by the model's declared structure (fewer right-hand-side calls), and
the reduced model keeps only its stiff states (the oil pressures) in the
implicit stage equations (ACTIVE_REDUCED). The embedded
first-order solution gives an error estimate; a substep whose scaled error
exceeds 1 is halved (down to ``dt / 2**MAX_HALVINGS``), and the next substep
may grow again. Inputs are held constant over an output step (zero-order
hold, as a 1 kHz controller applies them). After each substep the limit stops
are enforced (seed 002 Remark 1).

Deterministic: the same ``y0, U, p`` give bit-identical results.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hydraulics_sim.plants.ep_bench import model as ep_bench
from hydraulics_sim.plants.ep_bench.layout import N_INPUTS, N_PARAMS, N_STATES

GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
# Output steps between Jacobian updates when nothing else calls for one (needs_refresh),
# per model. Reduced 8 -> 16 measured (min of 200 runs; worst NRMSE vs Radau rtol 1e-8 on
# mixed 0.5 s): sweep 691 -> 635 ns per step, mixed 897 -> 856; worst NRMSE 0.329 ->
# 0.358 % (criterion 0.5 %). The detailed model stays at 8. 16 was tried again once the
# Jacobian followed the stops (_follow_holds): rhs calls per output step on mixed 2 s
# 4.11 -> 3.65 (effects off), 5.75 -> 5.36 (every model effect), NRMSE vs Radau within
# 0.3 %, but the full stroke with twice the configured flow forces reached 90 % at
# 361.99 ms instead of Radau's 363.01 (at 8: 363.13; test_effects' flow-forces test).
# Reduced 16 -> 32 once the stops were followed (mixed first 1.4 s vs Radau rtol 1e-8, worst
# NRMSE / substeps per step): effects off 0.063 -> 0.069 % / 1.137 -> 1.140, every model
# effect 0.018 -> 0.018 % / 1.156; ns per output step (best of 40) every model effect mixed
# 756 -> 729, sweep 588 -> 565; 128 random effect magnitudes 1.174 -> 1.171 substeps per
# step, max 1.233 -> 1.232. (64: off 0.080 %, every effect sweep 556 ns: kept at 32.)
JACOBIAN_EVERY_DETAILED = 8
JACOBIAN_EVERY_REDUCED = 32
INPUT_SCALE = np.array([24.0, 300.0, 1.0, 1.0, 1.0])  # V, rad/s, 1, 1, 1 (layout.INPUTS)
INPUT_CHANGE = 0.01
MAX_HALVINGS = 10

# typical magnitude of each state: finite-difference steps and absolute tolerances
# (velocities of the fast mechanical states are checked loosely: their error reaches the
# positions, which are checked tightly, only integrated over a substep)
STATE_SCALE = np.array([0.3, 100.0, 1.0e7, 1.0, 1.0e-3, 10.0, 1.0e7, 100.0, 0.1, 1.0, 1.0e7, 1.0e7, 10.0,
                        1.0e-4])  # (bristle deflection: F_c / sigma_0 is 10-100 um on a cylinder seal)
assert STATE_SCALE.size == N_STATES
DEFAULT_RTOL = 1.0e-2  # measured: NRMSE vs Radau 1e-8 is the same at 1e-3 and 1e-2 (0.22 %), set by the stops
DEFAULT_ATOL = 1.0e-4 * STATE_SCALE  # at rtol 1e-3; see atol_for
DEFAULT_ATOL[12] = 1.0  # shaft angle: only the ripple phase depends on it


def atol_for(rtol: float) -> np.ndarray:
    """Absolute tolerances that go with ``rtol`` (scaled with it); :func:`model_atol` then
    adapts them to a parameter set."""
    return DEFAULT_ATOL * (rtol / 1.0e-3)


# Friction forces change sign over a small regularisation velocity (spool: 1 mm/s, swash
# bearing: 1 mrad/s, cylinder: 0.5 mm/s on the reference bench); the default velocity
# tolerances (0.01 m/s, 0.1 rad/s, 1 mm/s at rtol 1e-2) do not resolve that, and the
# stick-slip phases drift from the reference. So a velocity whose friction is on is
# resolved to FRICTION_VELOCITY_RESOLUTION of its regularisation velocity (model_atol).
# Measured (detailed model, mixed 0.5 s, worst NRMSE of alpha / p / x vs Radau rtol 1e-8,
# substeps per 1 ms step): spool_friction alone 2.8 % -> 0.23 % (3.7 -> 5.7 substeps);
# all model effects 0.37 % -> 0.07 % (3.7 -> 8.5), and no longer chaotic: before, a 10x
# tighter spool tolerance alone gave 0.16 % and 100x 0.82 %; now 0.03 and 0.01 give
# 0.06 %. (The prototype: stick-slip needed a 30x tighter tolerance.)
# The swash bearing's velocity is not tightened (it was, to 0.1 mrad/s, until the Jacobian
# followed the friction zones, friction_moved): measured on mixed 1.4 s vs Radau rtol 1e-8,
# with the zone trigger, worst NRMSE / substeps per step: swash_friction alone 0.445 % / 2.55
# tightened, 0.446 % / 1.55 not; every model effect 0.095 % / 4.04 tightened, 0.064 % / 2.22
# not. (Without the trigger and not tightened: all 0.321 % / 2.80, spool_friction alone
# 0.676 % / 2.31, over the 0.5 %; with it 0.076 % / 2.07.)
FRICTION_VELOCITY_RESOLUTION = 0.1

JIT = ep_bench.JIT  # kernels that allocate nothing (no reference counting, see ep_bench.JIT)
ALLOCATING = ep_bench.ALLOCATING
INLINE = dict(JIT, inline="always")  # small helpers of step(): compiled into it
rhs = ep_bench.rhs
rhs_outputs = ep_bench.rhs_outputs
project = ep_bench.project
beyond_stop = ep_bench.beyond_stop
outputs = ep_bench.outputs
N_OUTPUTS = ep_bench.N_OUTPUTS


@nb.njit(**ALLOCATING)
def model_atol(atol, p):
    """``atol`` for parameter set ``p``: each velocity whose friction is on (detailed model:
    spool; both models: cylinder) is resolved to FRICTION_VELOCITY_RESOLUTION of the
    velocity over which that friction changes sign."""
    out = atol.copy()
    r = FRICTION_VELOCITY_RESOLUTION
    if p[ep_bench.P_MODEL_REDUCED] < 0.5:
        if ep_bench.spool_friction_on(p):
            j = ep_bench.Y_SPOOL_VELOCITY
            out[j] = min(out[j], r * p[ep_bench.P_SPOOL_FRICTION_VELOCITY])
    if ep_bench.cylinder_friction_on(p):
        j = ep_bench.Y_CYLINDER_VELOCITY
        out[j] = min(out[j], r * ep_bench.cylinder_friction_sign_velocity(p))
    return out


@nb.njit(**JIT)
def _lu_factor(a, piv):
    """In-place LU with partial pivoting (small dense n); False if singular. The diagonal
    of U is stored as its reciprocal (the solve multiplies: ~40 ns of 170 per solve)."""
    n = a.shape[0]
    for k in range(n):
        m = k
        big = abs(a[k, k])
        for r in range(k + 1, n):
            if abs(a[r, k]) > big:
                big = abs(a[r, k])
                m = r
        if big == 0.0:
            return False
        piv[k] = m
        if m != k:
            for c in range(n):
                a[k, c], a[m, c] = a[m, c], a[k, c]
        inv = 1.0 / a[k, k]
        for r in range(k + 1, n):
            f = a[r, k] * inv
            if f != 0.0:
                a[r, k] = f
                for c in range(k + 1, n):
                    a[r, c] -= f * a[k, c]
        a[k, k] = inv
    return True


def _colour_columns(pattern: np.ndarray) -> np.ndarray:
    """Greedy colouring of the Jacobian's columns: columns that share no row get the same
    colour and are perturbed together (Curtis, Powell, Reid, IMA J. Appl. Math. 13 (1974)
    117-119). A column that no derivative reads gets -1 (its Jacobian column is zero)."""
    colours = np.full(pattern.shape[1], -1, dtype=np.int64)
    rows_of_colour: list[np.ndarray] = []
    for j in sorted(range(pattern.shape[1]), key=lambda c: -int(pattern[:, c].sum())):
        if not pattern[:, j].any():
            continue
        for c, rows in enumerate(rows_of_colour):
            if not (rows & pattern[:, j]).any():
                colours[j] = c
                rows_of_colour[c] = rows | pattern[:, j]
                break
        else:
            colours[j] = len(rows_of_colour)
            rows_of_colour.append(pattern[:, j].copy())
    return colours


PATTERN_DETAILED = ep_bench.jacobian_pattern(False)
PATTERN_REDUCED = ep_bench.jacobian_pattern(True)
COLOURS_DETAILED = _colour_columns(PATTERN_DETAILED)
COLOURS_REDUCED = _colour_columns(PATTERN_REDUCED)
# States in the implicit stage equations, ``W = I - gamma h J[S, S]`` (identity elsewhere):
# a W-method keeps its order with any approximate Jacobian (Verwer et al. 1999); the states
# left out are integrated by the explicit part of the scheme (with J = 0, ROS2 is Heun's
# method, stable for |h lambda| < 2), and the error guard halves a substep where that fails.
# - detailed model: every state that moves but the cylinder's position and velocity (the
#   swash plate and spool oscillate at ~1 kHz with the flow forces, eigenvalues -500 +- 6300j
#   at 1 ms steps: they must be in S; the rod and its load move explicitly, as in the reduced
#   model, their chambers' pressures implicitly). Measured with the rod out of S (mixed, first
#   1.4 s, worst NRMSE vs Radau rtol 1e-8 / substeps per step): effects off 0.075 -> 0.076 % /
#   1.29 -> 1.31, every model effect 0.154 -> 0.154 % / 2.03 -> 1.90, cylinder friction alone
#   0.075 -> 0.076 %; the LU covers 8 states instead of 10; ns per output step (best of 40,
#   4 alternating runs) every model effect 3362-3483 -> 3009-3224, effects off 1677-1759 ->
#   1520-1665. The drive's speed (50 ms time constant) and the shaft angle are explicit too:
#   9 -> 7 colours per Jacobian (the pump pressure's row reads every other column); mixed
#   first 1.4 s, worst NRMSE / substeps: off 0.076 % / 1.31 -> 0.075 % / 1.35, every model
#   effect 0.154 % / 1.90 -> 0.154 % / 1.78, configured 0.048 -> 0.058 %; ns per output step
#   (mixed 2 s, best of 40, 3 alternating runs) every model effect 2405-2581 -> 2219-2278,
#   off 1066-1185 -> 1065-1068, slow sweep 770-864 -> 726-736. The coil current stays in S:
#   taken out as well, every model effect went to 0.894 % / 2.73 (the magnet force drives
#   the spool);
# - reduced model (seed 002 sec. 3): what the reduction leaves stiff on a 1 ms grid are the
#   oil volumes' pressures (bulk modulus over a volume times an orifice conductance): pump
#   line and cylinder chambers. Its other modes are slower than ~900 1/s on the reference
#   bench (Jacobian eigenvalues along the mixed scenario). Measured on mixed 2 s against
#   Radau rtol 1e-8: worst NRMSE 0.22 % (effects off) / 0.11 % (all on) with S = these 3
#   states, 0.36 / 0.30 % with all 10 moving states, at 1.3-1.7x the speed; also fewer
#   substeps, because the finite differences of the stop states across their switching
#   points (e.g. d(dv)/dv ~ -1.7e9 1/s at a cylinder stop) no longer enter W.
_MOVING_DETAILED = PATTERN_DETAILED.any(axis=0) | PATTERN_DETAILED.any(axis=1)
_MOVING_DETAILED[[ep_bench.Y_CYLINDER_POSITION, ep_bench.Y_CYLINDER_VELOCITY,
                  ep_bench.Y_DRIVE_SPEED, ep_bench.Y_SHAFT_ANGLE, ep_bench.Y_CYLINDER_BRISTLE_DEFLECTION]] = False
ACTIVE_DETAILED = np.flatnonzero(_MOVING_DETAILED).astype(np.int64)
STAGE_PATTERN_DETAILED = PATTERN_DETAILED & np.outer(_MOVING_DETAILED, _MOVING_DETAILED)
STAGE_COLOURS_DETAILED = _colour_columns(STAGE_PATTERN_DETAILED)
ACTIVE_REDUCED = np.array([ep_bench.Y_PUMP_PRESSURE, ep_bench.Y_CYLINDER_PRESSURE_A, ep_bench.Y_CYLINDER_PRESSURE_B],
                          dtype=np.int64)


def _restrict(colours: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Colours of the active columns only (renumbered), -1 for the others."""
    out = np.full_like(colours, -1)
    used = sorted({int(colours[j]) for j in active if colours[j] >= 0})
    for j in active:
        if colours[j] >= 0:
            out[j] = used.index(int(colours[j]))
    return out


STAGE_COLOURS_REDUCED = _restrict(COLOURS_REDUCED, ACTIVE_REDUCED)


def _split_leading(pattern: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split the active states into a leading part solved first, one state at a time, and
    the rest (LU-factored). A state leads if its derivative reads no active state but
    itself and the leading states before it: W is then block lower triangular, its
    leading rows are solved by substitution and only the rest needs a dense LU.
    Detailed model: coil current (11), drive speed, shaft angle lead (13 -> 10 states in
    the LU: ~55 % fewer operations per factorisation, ~40 % per solve)."""
    lead: list[int] = []
    candidates = [int(j) for j in active]
    found = True
    while found:
        found = False
        for j in candidates:
            if j in lead:
                continue
            reads = {int(c) for c in np.flatnonzero(pattern[j])} & set(candidates) - {j}
            if reads <= set(lead):
                lead.append(j)
                found = True
    rest = [j for j in candidates if j not in lead]
    return np.array(lead, dtype=np.int64), np.array(rest, dtype=np.int64)


LEAD_DETAILED, REST_DETAILED = _split_leading(PATTERN_DETAILED, ACTIVE_DETAILED)
LEAD_REDUCED, REST_REDUCED = _split_leading(PATTERN_REDUCED, ACTIVE_REDUCED)
WORK_ROWS = 15  # rows of the ``work`` scratch array of :func:`step` (7: friction slopes; 8-14: stop holds)

# A regularised friction sign is a stiff damper inside its zone (|v| < a few v_eps) and
# nothing outside: the swash bearing's slope goes from ~0 to ~5e5 1/s there. A Jacobian
# formed outside the zone does not know it, and the substeps collapse to the explicit
# stability limit (h |lambda| < 2: ~4 us, the 100-461-substep output steps of "detailed,
# all on"). So when a friction slope (ep_bench.friction_slopes) has moved by
# FRICTION_SLOPE_CHANGE from the one the Jacobian holds, where it matters on the substep
# taken (h * slope > FRICTION_SLOPE_STIFF), the new slope replaces it (_follow_friction;
# formerly the Jacobian was formed anew there: 9 rhs calls).
FRICTION_SLOPE_CHANGE = 4.0
FRICTION_SLOPE_STIFF = 0.5


@nb.njit(**JIT)
def _fd_step(y, j):
    return 1.5e-8 * max(abs(y[j]), STATE_SCALE[j])


@nb.njit(**JIT)
def jacobian_dense(t, y, u, p, f0, jac, ytmp, ftmp):
    """Forward-difference Jacobian, one column per rhs call (the reference for :func:`jacobian`)."""
    n = y.shape[0]
    for j in range(n):
        h = _fd_step(y, j)
        for k in range(n):
            ytmp[k] = y[k]
        ytmp[j] += h
        rhs(t, ytmp, u, p, ftmp)
        for k in range(n):
            jac[k, j] = (ftmp[k] - f0[k]) / h


def _groups(colours: np.ndarray, pattern: np.ndarray) -> tuple[np.ndarray, ...]:
    """The colouring as index lists for :func:`_grouped_differences`: the columns of colour
    c are ``columns[column_start[c]:column_start[c + 1]]``, the rows that read column j
    ``rows[row_start[j]:row_start[j + 1]]``."""
    coloured = np.flatnonzero(colours >= 0)
    columns = coloured[np.argsort(colours[coloured], kind="stable")]
    column_start = np.concatenate(([0], np.cumsum(np.bincount(colours[coloured]))))
    _, rows = np.nonzero(pattern.T)   # the pattern's entries column by column, rows ascending
    row_start = np.concatenate(([0], np.cumsum(pattern.sum(axis=0))))
    return (column_start.astype(np.int64), columns.astype(np.int64), row_start.astype(np.int64),
            rows.astype(np.int64))


# (index lists, not scans of colours and pattern per colour: 13 x 13 tests per colour cost
# ~300-500 ns per Jacobian of the detailed model)
# (numba takes them as separate globals: it cannot star-unpack into an inlined call)
G_CS_DETAILED, G_C_DETAILED, G_RS_DETAILED, G_R_DETAILED = _groups(COLOURS_DETAILED, PATTERN_DETAILED)
G_CS_REDUCED, G_C_REDUCED, G_RS_REDUCED, G_R_REDUCED = _groups(COLOURS_REDUCED, PATTERN_REDUCED)
S_CS_DETAILED, S_C_DETAILED, S_RS_DETAILED, S_R_DETAILED = _groups(STAGE_COLOURS_DETAILED, STAGE_PATTERN_DETAILED)
S_CS_REDUCED, S_C_REDUCED, S_RS_REDUCED, S_R_REDUCED = _groups(STAGE_COLOURS_REDUCED, PATTERN_REDUCED)


@nb.njit(**INLINE)
def embedded_error(y, k1, k2, err, h, atol, rtol):
    """ROS2's new solution y + 1.5 h k1 + 0.5 h k2 into ``err``, and the error of its
    embedded first-order one (y + h k1), 0.5 h (k1 + k2), against its scale
    atol + rtol max(|y|, |y_new|) per state. Returns ``(too_large, small)``: too large (or
    not finite) anywhere; below a quarter of it everywhere (the substep may double).
    Compared, not divided (13 divisions per substep)."""
    too_large = False
    small = True
    for k in range(y.shape[0]):
        err[k] = y[k] + 1.5 * h * k1[k] + 0.5 * h * k2[k]
        scale = atol[k] + rtol * max(abs(y[k]), abs(err[k]))
        e = abs(0.5 * h * (k1[k] + k2[k]))
        if not e <= scale:
            too_large = True
        if not e < 0.25 * scale:
            small = False
    return too_large, small


@nb.njit(**INLINE)
def _grouped_differences(t, y, u, p, f0, jac, ytmp, ftmp, column_start, columns, row_start, rows):
    """Forward differences of the columns with a colour, one rhs call per colour (columns
    of one colour share no row of the pattern; index lists from :func:`_groups`); the other
    entries are zero."""
    n = y.shape[0]
    for r in range(n):
        ytmp[r] = y[r]
        for c in range(n):
            jac[r, c] = 0.0
    for colour in range(column_start.shape[0] - 1):
        for a in range(column_start[colour], column_start[colour + 1]):
            j = columns[a]
            ytmp[j] = y[j] + _fd_step(y, j)
        rhs(t, ytmp, u, p, ftmp)
        for a in range(column_start[colour], column_start[colour + 1]):
            j = columns[a]
            h = _fd_step(y, j)
            for b in range(row_start[j], row_start[j + 1]):
                r = rows[b]
                jac[r, j] = (ftmp[r] - f0[r]) / h
            ytmp[j] = y[j]


@nb.njit(**JIT)
def jacobian(t, y, u, p, f0, jac, ytmp, ftmp):
    """Forward-difference Jacobian with grouped columns (``ep_bench.jacobian_pattern``):
    one rhs call per colour, 9 instead of 13 (detailed) and 7 (reduced). Equal to
    :func:`jacobian_dense` entry for entry where the pattern holds."""
    if p[ep_bench.P_MODEL_REDUCED] >= 0.5:
        _grouped_differences(t, y, u, p, f0, jac, ytmp, ftmp, G_CS_REDUCED, G_C_REDUCED, G_RS_REDUCED,
                             G_R_REDUCED)
    else:
        _grouped_differences(t, y, u, p, f0, jac, ytmp, ftmp, G_CS_DETAILED, G_C_DETAILED, G_RS_DETAILED,
                             G_R_DETAILED)


@nb.njit(**JIT)
def stage_jacobian(t, y, u, p, f0, jac, ytmp, ftmp):
    """The columns of the Jacobian the stage equations use (ACTIVE_*): the detailed model's
    9 (7 rhs calls), the 3 pressures of the reduced one (3 calls)."""
    if p[ep_bench.P_MODEL_REDUCED] >= 0.5:
        _grouped_differences(t, y, u, p, f0, jac, ytmp, ftmp, S_CS_REDUCED, S_C_REDUCED, S_RS_REDUCED,
                             S_R_REDUCED)
    else:
        _grouped_differences(t, y, u, p, f0, jac, ytmp, ftmp, S_CS_DETAILED, S_C_DETAILED, S_RS_DETAILED,
                             S_R_DETAILED)


@nb.njit(**INLINE)
def _solve_active(w, piv, lead, rest, jac, gh, b, scratch):
    """``b <- W^-1 b`` with ``W = I - gh J`` on the active states (the others' rows of W
    are the identity): first the leading states by substitution (:func:`_split_leading`),
    then the rest with the LU factors in ``w`` (:func:`_lu_factor`: reciprocal
    diagonal), its right-hand side less the coupling to the leading states. Inlined
    into step() and indexed in place: as a called function on array views it cost more
    than its arithmetic (reduced model: 166 ns of 714 per output step for its two 3x3
    solves)."""
    nl = lead.shape[0]
    for a in range(nl):
        i = lead[a]
        acc = b[i]
        for c in range(a):
            acc += gh * jac[i, lead[c]] * b[lead[c]]
        b[i] = acc / (1.0 - gh * jac[i, i])
    nr = rest.shape[0]
    for a in range(nr):
        acc = b[rest[a]]
        for c in range(nl):
            acc += gh * jac[rest[a], lead[c]] * b[lead[c]]
        scratch[a] = acc
    for k in range(nr):
        m = piv[k]
        if m != k:
            scratch[k], scratch[m] = scratch[m], scratch[k]
    for r in range(1, nr):
        acc = scratch[r]
        for c in range(r):
            acc -= w[r, c] * scratch[c]
        scratch[r] = acc
    for r in range(nr - 1, -1, -1):
        acc = scratch[r]
        for c in range(r + 1, nr):
            acc -= w[r, c] * scratch[c]
        scratch[r] = acc * w[r, r]
    for a in range(nr):
        b[rest[a]] = scratch[a]


assert LEAD_REDUCED.size == 0 and REST_REDUCED.size == 3   # _solve_reduced
R0, R1, R2 = (int(j) for j in REST_REDUCED)


@nb.njit(**INLINE)
def _solve_reduced(w, piv, b):
    """:func:`_solve_active` for the reduced model (no leading states, its three pressures
    REST_REDUCED in the LU), written out: the same operations in the same order (results bit
    for bit), without the loop set-up and index arithmetic of the general n (two solves per
    substep)."""
    s0 = b[R0]
    s1 = b[R1]
    s2 = b[R2]
    if piv[0] == 1:
        s0, s1 = s1, s0
    elif piv[0] == 2:
        s0, s2 = s2, s0
    if piv[1] == 2:
        s1, s2 = s2, s1
    s1 -= w[1, 0] * s0
    s2 -= w[2, 0] * s0
    s2 -= w[2, 1] * s1
    s2 = s2 * w[2, 2]
    s1 = (s1 - w[1, 2] * s2) * w[1, 1]
    acc = s0 - w[0, 1] * s1
    acc -= w[0, 2] * s2
    b[R0] = acc * w[0, 0]
    b[R1] = s1
    b[R2] = s2


@nb.njit(**INLINE)
def _solve_stage(reduced, w, piv, lead, rest, jac, gh, b, scratch):
    """``b <- W^-1 b`` for the model of step(): :func:`_solve_reduced` or :func:`_solve_active`."""
    if reduced:
        _solve_reduced(w, piv, b)
    else:
        _solve_active(w, piv, lead, rest, jac, gh, b, scratch)


@nb.njit(**INLINE)
def friction_moved(y, p, h, slopes):
    """True if a friction slope at ``y`` has moved by FRICTION_SLOPE_CHANGE from the one
    in ``slopes[:N_FRICTION]`` (the Jacobian's) where ``h * slope > FRICTION_SLOPE_STIFF``;
    ``slopes[N_FRICTION:2 N_FRICTION]`` takes the slopes at ``y``."""
    now = slopes[ep_bench.N_FRICTION:2 * ep_bench.N_FRICTION]
    ep_bench.friction_slopes(y, p, now)
    for k in range(ep_bench.N_FRICTION):
        a = now[k] * h
        b = slopes[k] * h
        if max(a, b) > FRICTION_SLOPE_STIFF and (a > FRICTION_SLOPE_CHANGE * b or b > FRICTION_SLOPE_CHANGE * a):
            return True
    return False


N_PAIRS = ep_bench.STOP_PAIRS.shape[0]
# work rows of step(): HOLDS: [k] 1 if stop pair k is held in ``jac`` (its two rows zeroed),
# [N_PAIRS + k] 1 if its free-motion rows are saved in work[SAVED + 2k : SAVED + 2k + 2]
HOLDS = 8
SAVED = 9


@nb.njit(**INLINE)
def _form_jacobian(t, y, u, p, f0, jac, ytmp, ftmp, factored, work):
    """The stage Jacobian at ``(t, y)`` (f0 = f(t, y)); empties the factored W slots and
    records the friction slopes and the stop holds it was formed at."""
    stage_jacobian(t, y, u, p, f0, jac, ytmp, ftmp)
    factored[:] = -1.0
    ep_bench.friction_slopes(y, p, work[7])
    holds = work[HOLDS]
    for k in range(N_PAIRS):
        holds[k] = 1.0 if ep_bench.held_on_stop(y, f0, p, k) else 0.0
        holds[N_PAIRS + k] = 0.0


@nb.njit(**INLINE)
def _follow_holds(t, y, u, p, f0, jac, ytmp, ftmp, factored, work):
    """Detailed model: the Jacobian follows the limit stops without being formed anew
    (9 rhs calls; stop contacts came 0.14 times per output step with every effect on,
    mixed scenario). A stop that holds its state (ep_bench.held_on_stop, from
    ``f0 = f(t, y)``) has those two rows zeroed in ``jac``, as a difference
    quotient formed there gives them, so the stages keep the state on its stop (the
    frozen free-motion rows would move it off); its free-motion rows are kept aside and
    put back when it leaves the stop (formed anew if there are none: the Jacobian was
    formed while it was held). A W-method keeps its order with any approximate Jacobian
    (Verwer et al. 1999); it needs the stiffness that changed."""
    holds = work[HOLDS]
    for k in range(N_PAIRS):
        held = ep_bench.held_on_stop(y, f0, p, k)
        if held == (holds[k] > 0.5):
            continue
        factored[:] = -1.0
        r = SAVED + 2 * k
        if held:
            for c in range(jac.shape[1]):
                for i in range(2):
                    row = ep_bench.STOP_PAIRS[k, i]
                    work[r + i, c] = jac[row, c]
                    jac[row, c] = 0.0
            holds[k] = 1.0
            holds[N_PAIRS + k] = 1.0
        elif holds[N_PAIRS + k] > 0.5:
            for c in range(jac.shape[1]):
                for i in range(2):
                    jac[ep_bench.STOP_PAIRS[k, i], c] = work[r + i, c]
            holds[k] = 0.0
        else:
            _form_jacobian(t, y, u, p, f0, jac, ytmp, ftmp, factored, work)
            return


@nb.njit(**INLINE)
def _follow_friction(jac, factored, work):
    """Detailed model, after friction_moved: each regularised sign's slope at the new state
    (``work[7, N_FRICTION:]``) replaces the one the Jacobian was formed with on its
    velocity's diagonal (the acceleration falls with the slope: -slope), in the kept
    free-motion row if that velocity's stop holds it (none kept: left as formed).
    Empties the factored W slots."""
    slopes = work[7]
    holds = work[HOLDS]
    nf = ep_bench.N_FRICTION
    for k in range(nf):
        j = ep_bench.FRICTION_VELOCITIES[k]
        change = slopes[nf + k] - slopes[k]
        slopes[k] = slopes[nf + k]
        pair = ep_bench.FRICTION_PAIRS[k]
        if holds[pair] < 0.5:
            jac[j, j] -= change
        elif holds[N_PAIRS + pair] > 0.5:
            work[SAVED + 2 * pair + 1, j] -= change
    factored[:] = -1.0


W_SLOTS = MAX_HALVINGS + 2  # factored W kept per substep level dt/2**L (L = 0..MAX_HALVINGS), + 1 other


@nb.njit(**ALLOCATING)
def workspace(n):
    """Scratch arrays of :func:`step` for ``n`` states: ``(work, jac, w, piv, factored)``."""
    return (np.zeros((WORK_ROWS, n)), np.empty((n, n)), np.empty((W_SLOTS, n, n)),
            np.empty((W_SLOTS, n), dtype=np.int64), np.full(W_SLOTS, -1.0))


@nb.njit(**INLINE)
def _w_slot(h, dt):
    """Slot of the factored W for substep ``h``: its halving level L where ``h == dt / 2**L``
    (the error guard only halves and doubles), else the last slot (a shortened last substep)."""
    level = 0
    hh = dt
    while hh > h and level < MAX_HALVINGS:
        hh *= 0.5
        level += 1
    return level if hh == h else W_SLOTS - 1


# inlined into _run (and still callable from Python: the sim node's plant): measured, the
# reduced model's output step 702-744 -> 589-654 ns on the slow sweep, 850-896 -> 725-819 on
# mixed (best of 40, 5 alternating runs each); the detailed model's within the noise
@nb.njit(**INLINE)
def step(t, y, u, p, dt, h_try, atol, rtol, work, jac, w, piv, refresh, factored, u_out, out, with_outputs):
    """Advance ``y`` in place from ``t`` to ``t + dt``. Returns ``(h_next, substeps, rejected)``.

    With ``with_outputs``, first ``outputs(y, u_out, p, out)`` of the state it starts
    from (the previous output step's result under that step's inputs ``u_out``), from
    the same evaluation as the step's first right-hand side (``ep_bench.rhs_outputs``).

    Scratch from :func:`workspace`: ``work`` (WORK_ROWS, n), ``jac`` (n, n), and per substep
    level ``w`` (W_SLOTS, n, n), ``piv`` (W_SLOTS, n), ``factored`` (W_SLOTS,): the LU
    factors of ``W = I - gamma h J`` and the ``h`` each slot holds (negative: none).
    ``refresh``: form the Jacobian anew (else reuse ``jac`` from an earlier step,
    which a W-method allows; see :func:`needs_refresh`); that empties every slot.
    Keeping a factored ``W`` per level spares the refactorisation when the error guard
    halves a substep and doubles it back (detailed model, every effect on, mixed 2 s: 4217
    factorisations of the 13 x 13 ``W`` with one slot). ``W`` covers the model's ACTIVE_*
    states only (the other states take the explicit part of the scheme); of those, the
    LEAD_* ones are solved by substitution and the REST_* ones are LU-factored (the
    top-left block of each slot).
    """
    n = y.shape[0]
    f0 = work[0]
    k1 = work[1]
    k2 = work[2]
    ytmp = work[3]
    ftmp = work[4]
    err = work[5]
    scratch = work[6]
    slopes = work[7]
    reduced = p[ep_bench.P_MODEL_REDUCED] >= 0.5
    lead = LEAD_REDUCED if reduced else LEAD_DETAILED
    rest = REST_REDUCED if reduced else REST_DETAILED
    nr = rest.shape[0]
    if with_outputs:
        rhs_outputs(t, y, u, p, f0, u_out, out)
    else:
        rhs(t, y, u, p, f0)
    if refresh:
        _form_jacobian(t, y, u, p, f0, jac, ytmp, ftmp, factored, work)
    remaining = dt
    # h_prop: the substep size the error control proposes, a power-of-two fraction of dt
    # (so the factored W of its level is reused); the last substep of a step is cut to
    # what remains, and that cut is not carried into the next step. (It was: a step whose
    # substeps left 10 ns for the last one started the next at 20 ns and took ~47
    # substeps to double back, the "h_in 0 us" steps of the mixed scenario.)
    h_prop = min(h_try, dt)
    h_min = dt / 2.0 ** MAX_HALVINGS
    substeps = 0
    rejected = 0
    f0_stale = False  # f0 is f(tt, y) unless a substep has moved y since
    tt = t
    while remaining > 1e-15 * dt:
        if f0_stale:
            rhs(tt, y, u, p, f0)
            f0_stale = False
        if not reduced:
            _follow_holds(tt, y, u, p, f0, jac, ytmp, ftmp, factored, work)
        h = min(h_prop, remaining)
        slot = _w_slot(h, dt)
        ws = w[slot]
        ps = piv[slot]
        gh = GAMMA * h
        if factored[slot] != h:
            for r in range(nr):
                for c in range(nr):
                    ws[r, c] = -gh * jac[rest[r], rest[c]]
                ws[r, r] += 1.0
            _lu_factor(ws[:nr, :nr], ps)
            factored[slot] = h
        for k in range(n):
            k1[k] = f0[k]
        _solve_stage(reduced, ws, ps, lead, rest, jac, gh, k1, scratch)
        for k in range(n):
            ytmp[k] = y[k] + h * k1[k]
        rhs(tt + h, ytmp, u, p, ftmp)
        for k in range(n):
            k2[k] = ftmp[k] - 2.0 * k1[k]
        _solve_stage(reduced, ws, ps, lead, rest, jac, gh, k2, scratch)
        too_large, small = embedded_error(y, k1, k2, err, h, atol, rtol)
        # A substep that runs into a limit stop is not refined further than dt/8: the
        # stop makes the right-hand side jump, so the error estimate would not shrink
        # with h and the step size would collapse towards the contact (Zeno).
        contact = h <= 0.125 * dt and beyond_stop(err, p)
        if too_large and h > h_min and not contact:
            h_prop *= 0.5
            while h_prop >= h:   # a cut last substep: the next power-of-two fraction below it
                h_prop *= 0.5
            rejected += 1
            continue
        for k in range(n):
            y[k] = err[k]
        f0_stale = True
        # the Jacobian follows a stop reached (_follow_holds, at the next substep's start;
        # the reduced model: formed anew), the cavitation floor (formed anew) and a friction
        # term entering or leaving its stiff zone (friction_moved, _follow_friction)
        hit = project(y, p)
        if hit & ep_bench.FLOOR_HIT or (reduced and hit):
            rhs(tt + h, y, u, p, f0)
            f0_stale = False
            _form_jacobian(tt + h, y, u, p, f0, jac, ytmp, ftmp, factored, work)
        elif not reduced and friction_moved(y, p, h, slopes):
            _follow_friction(jac, factored, work)
        tt += h
        remaining -= h
        substeps += 1
        if small and h == h_prop:
            h_prop = min(2.0 * h_prop, dt)
    return h_prop, substeps, rejected


@nb.njit(**INLINE)
def needs_refresh(k, u, u_ref, last_rejected, p):
    """Jacobian policy: anew every JACOBIAN_EVERY_* steps (model of ``p``), after a step
    that had to shrink its substeps, and when an input has moved by more than
    INPUT_CHANGE of its scale since the last update (then ``u_ref`` takes the new inputs)."""
    every = JACOBIAN_EVERY_REDUCED if p[ep_bench.P_MODEL_REDUCED] >= 0.5 else JACOBIAN_EVERY_DETAILED
    refresh = k % every == 0 or last_rejected > 0
    if not refresh:
        for j in range(u.shape[0]):
            if abs(u[j] - u_ref[j]) > INPUT_CHANGE * INPUT_SCALE[j]:
                refresh = True
                break
    if refresh:
        for j in range(u.shape[0]):
            u_ref[j] = u[j]
    return refresh


@nb.njit(**ALLOCATING)
def simulate(y0, inputs, p, dt, atol, rtol, out_y, out):
    """Run ``inputs`` (T, n_inputs), one row per output step of ``dt`` [s], from ``y0``.

    Writes the state after each step to ``out_y`` (T, n) and the outputs to ``out``
    (T, OUT_WIDTH: the tail is scratch). Returns the total number of substeps. ``y0`` is
    not modified. Shapes are checked (ValueError): the compiled loops index without
    bounds checks, and a short buffer would be written past its end (values: the
    callers in bench.py).
    """
    _check_shapes(y0, inputs, p, atol)
    if out.shape[0] != inputs.shape[0] or out.shape[1] < ep_bench.OUT_WIDTH:
        raise ValueError("solver.simulate: out must be (T, ep_bench.OUT_WIDTH) for T input rows")
    if out_y.shape[0] != inputs.shape[0] or out_y.shape[1] != N_STATES:
        raise ValueError("solver.simulate: out_y must be (T, N_STATES) for T input rows")
    return _run(y0, inputs, p, dt, atol, rtol, out, out_y, True)


@nb.njit(**ALLOCATING)
def _check_shapes(y0, inputs, p, atol):
    """The shapes :func:`simulate` and :func:`simulate_batch` need of one run's arguments."""
    if y0.shape[0] != N_STATES:
        raise ValueError("solver: y0 must hold N_STATES values (layout.STATES)")
    if inputs.shape[1] != N_INPUTS:
        raise ValueError("solver: inputs must be (T, N_INPUTS) (layout.INPUTS)")
    if p.shape[0] != N_PARAMS:
        raise ValueError("solver: a parameter set must hold N_PARAMS values (layout.PARAMETERS)")
    if atol.shape[0] != N_STATES:
        raise ValueError("solver: atol must hold N_STATES values")


@nb.njit(**ALLOCATING)
def _run(y0, inputs, p, dt, atol, rtol, out, out_y, keep_states):
    """The output-step loop shared by :func:`simulate` and :func:`simulate_batch`: its
    buffers, then :func:`_loop`."""
    y = y0.copy()
    p = p.copy()   # its derived slots from its physics (a batch row may have been changed)
    ep_bench.derive(p)
    atol = model_atol(atol, p)
    work, jac, w, piv, factored = workspace(y0.shape[0])
    u_ref = inputs[0].copy()
    return _loop(y, inputs, p, dt, atol, rtol, out, out_y, keep_states, work, jac, w, piv, factored, u_ref)


# The loop allocates nothing (JIT: no reference counting): under NRT, each output step's
# row views (inputs[k], out[k - 1]) and step()'s views of its scratch (work[0..7], w[slot],
# piv[slot]) cost an atomic increment and decrement each. Measured (mixed 2 s / slow sweep
# 10 s, ns per output step, best of 40, 3 alternating runs, with the model and solver
# kernels also without it): detailed off 1496-1502 -> 1068-1125 (sweep 1114-1141 -> 775-793),
# every model effect 2932-3007 -> 2429-2581, reduced off 659-734 -> 525-550 (sweep 561-580
# -> 431-452)
@nb.njit(**JIT)
def _loop(y, inputs, p, dt, atol, rtol, out, out_y, keep_states, work, jac, w, piv, factored, u_ref):
    n = y.shape[0]
    h = dt
    total = 0
    rejected = 0
    steps = inputs.shape[0]
    for k in range(steps):
        u = inputs[k]
        # the outputs of step k - 1 come with step k's first right-hand side (same state)
        h, substeps, rejected = step(k * dt, y, u, p, dt, h, atol, rtol, work, jac, w, piv,
                                     needs_refresh(k, u, u_ref, rejected, p), factored,
                                     inputs[max(k - 1, 0)], out[max(k - 1, 0)], k > 0)
        total += substeps
        if keep_states:
            for j in range(n):
                out_y[k, j] = y[j]
    if steps > 0:
        outputs(y, inputs[steps - 1], p, out[steps - 1])
    return total


@nb.njit(parallel=True, **ALLOCATING)
def simulate_batch(y0, inputs, params, dt, atol, rtol, out):
    """Simulate a batch of parameter sets ``params`` (B, n_params) on the same ``inputs``
    (T, n_inputs) from ``y0`` (B, n), in parallel over the batch. Outputs to ``out``
    (B, T, N_OUTPUTS). Returns substeps per member (B,)."""
    batch = params.shape[0]
    if y0.shape[0] != batch:
        raise ValueError("solver.simulate_batch: y0 must be (B, N_STATES) for B parameter sets")
    if batch > 0:
        _check_shapes(y0[0], inputs, params[0], atol)
    if out.shape[0] != batch or out.shape[1] != inputs.shape[0] or out.shape[2] < ep_bench.OUT_WIDTH:
        raise ValueError("solver.simulate_batch: out must be (B, T, ep_bench.OUT_WIDTH)")
    counts = np.zeros(batch, dtype=np.int64)
    no_states = np.empty((1, 1))
    for b in nb.prange(batch):
        counts[b] = _run(y0[b], inputs, params[b], dt, atol, rtol, out[b], no_states, False)
    return counts
