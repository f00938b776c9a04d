"""The measured maps of seed 001 (Yan et al., "Exploring the Essence of Servo Pump
Control", Processes 2022, 10, 786), Appendix A, and how this project reads them.

The appendix gives the fitted coefficients but names no variable and no unit. The
readings below are the ones that make the maps agree with the paper's text and with a
pump of the size the flow map implies; each is checked in ``test/test_espcs_model.py``.

- **Eq. (28), the dead zone** (a sum of six Gaussians). The text: at low speed, with the
  pump's port closed, "record the maximum pressure that can be achieved ... under
  different rotational speeds ... and the same operation is performed when the pump is
  reversed". Read as ``p_hold(n)``: the pressure [bar] a blocked port holds at shaft
  speed ``n`` [rpm]. Checks: it is 2.5 bar at rest and rises on both sides of zero to
  250 bar at +47 rpm and 219 bar at -45 rpm (both directions, as the text says), and
  ``D n / p`` at those points gives a leakage of 2.4e-13 m^3/(s Pa), the order the
  three laminar gaps of sec. 3.2 give for a 7.6 cm^3/rev pump. The fit holds on
  [-45.6, +47.4] rpm, each branch rising from the minimum near 0 rpm to its peak;
  beyond them it falls again (a Gaussian's tail, not the pump), so the inverse
  :func:`hold_speed` is taken on the rising branches only and held at the peak.
- **Eq. (29), the flow envelope** (a cubic in two variables). Read as the delivered
  flow [l/min] at pressure ``x`` [bar] and speed ``y`` [rpm]: then ``p01`` is the
  displacement, 7.58 cm^3/rev, and the flow falls with pressure at every speed on
  0-250 bar and 0-2000 rpm (the other reading, ``x`` the speed, gives a flow that falls
  with speed). Its terms in ``y`` alone are the displacement and the speed's own
  nonlinearity; the terms in ``x`` alone are a loss at rest, which the dead zone (28)
  already holds; so the *envelope effect* is the speed-dependent loss, the cross terms
  ``-(p11 x y + p21 x^2 y + p12 x y^2)``: 0.44 l/min at 100 bar and 1000 rpm, 1.6 l/min
  (6 %) at 250 bar and 2000 rpm.
- **Eqs. (30)-(31), the cylinder friction**: two Fourier series over one time variable,
  the friction force [N] and the cylinder velocity [m/s] of the same sine test (``w1``
  and ``w2`` agree, 2.52 rad/s: a 2.49 s period), "linked with time as the link". Read
  so, the two give a friction-velocity loop; it opposes the motion on both strokes
  (-2.5 kN extending at 0.6 m/s, +1.1 kN retracting), asymmetric as a single-rod
  cylinder's seals are. Eq. (31) as printed has typos: ``a33`` twice (the appendix has
  ``a32``), ``sin x w2`` for the third sine and no sign before ``b36``; read as
  ``a3k cos(k x w2) + b3k sin(k x w2)``. The static map :func:`friction_table` is the
  loop's mean over the two branches, per velocity bin, where the friction opposes the
  motion; below :data:`FRICTION_RAMP` m/s it ramps linearly through zero (a viscous
  regularisation: the loop has no samples at rest).
"""
from __future__ import annotations

import numpy as np

# Eq. (28): (a, b, c) of each Gaussian a exp(-((n - b)/c)^2), n [rpm], result [bar]
DEAD_ZONE = ((250.7, 47.38, 17.13), (10.06, -28.34, 8.063), (218.6, -45.57, 18.57),
             (46.14, 27.08, 11.51), (12.43, 16.09, 9.141), (27.45, -20.04, 11.17))
# Eq. (29): p_ij multiplies x^i y^j, x pressure [bar], y speed [rpm], result [l/min]
ENVELOPE = {(0, 0): 0.07542, (1, 0): -0.011, (0, 1): 0.007577, (2, 0): 1.085e-4, (1, 1): -5.464e-6,
            (0, 2): -5.951e-7, (3, 0): -3.689e-7, (2, 1): 2.583e-9, (1, 2): 7.639e-10, (0, 3): 1.645e-10}
ENVELOPE_RANGE = (250.0, 2000.0)    # [bar], [rpm]: where the fit was measured (Figure 16's axes)
# Eq. (30): friction [N] = a00 + sum_k a2k cos(k t w1) + b2k sin(k t w1)
FRICTION_A0, FRICTION_W = -664.0, 2.52
FRICTION_AB = ((2120.0, -865.1), (-116.6, 5.931), (-267.9, 593.3), (84.01, -78.01), (-83.38, -284.8))
# Eq. (31): velocity [m/s] = a01 + sum_k a3k cos(k t w2) + b3k sin(k t w2)
VELOCITY_A0, VELOCITY_W = 2.831e-5, 2.523
VELOCITY_AB = ((-0.3626, 0.482), (-0.0002265, 5.446e-5), (0.07728, -0.005133), (0.0001464, -0.0001172),
               (-0.008805, 0.05138), (-0.0001165, 3.717e-5), (-0.03001, -0.01099), (0.000395, 5.017e-5))
FRICTION_RAMP = 0.02     # [m/s]: below it the static map ramps linearly through zero
BAR, RPM, LPM = 1.0e5, 2.0 * np.pi / 60.0, 1.0e-3 / 60.0


def hold_pressure_bar(speed_rpm):
    """Eq. (28): the pressure [bar] a blocked port holds at ``speed_rpm``."""
    n = np.asarray(speed_rpm, dtype=float)
    return sum(a * np.exp(-((n - b) / c) ** 2) for a, b, c in DEAD_ZONE)


def hold_speed_table(points: int = 257) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The inverse of (28) on its rising branches: pressures [Pa] (0 to the lower of the
    two peaks) and the speed [rad/s] that holds each, forward (>= 0) and reversed (<= 0).
    Below the map's value at rest (2.5 bar) the speed is 0."""
    n = np.linspace(-60.0, 60.0, 24001)
    p = hold_pressure_bar(n)
    low = int(np.argmin(np.where(np.abs(n) < 5.0, p, np.inf)))    # the minimum near rest
    peak_f = low + int(np.argmax(p[low:]))
    peak_r = int(np.argmax(p[:low + 1]))
    top = min(p[peak_f], p[peak_r])
    grid = np.linspace(0.0, top, points)
    forward = np.interp(grid, np.maximum.accumulate(p[low:peak_f + 1]), n[low:peak_f + 1])
    branch = p[peak_r:low + 1][::-1]
    reverse = np.interp(grid, np.maximum.accumulate(branch), n[peak_r:low + 1][::-1])
    forward = np.where(grid <= p[low], 0.0, np.maximum(forward, 0.0))
    reverse = np.where(grid <= p[low], 0.0, np.minimum(reverse, 0.0))
    return grid * BAR, forward * RPM, reverse * RPM


def envelope_flow_lpm(pressure_bar, speed_rpm):
    """Eq. (29): the delivered flow [l/min] at ``pressure_bar`` and ``speed_rpm``."""
    x, y = np.asarray(pressure_bar, dtype=float), np.asarray(speed_rpm, dtype=float)
    return sum(c * x ** i * y ** j for (i, j), c in ENVELOPE.items())


def envelope_loss(pressure_pa, speed_rad_s):
    """The speed-dependent loss of (29) [m^3/s] (the cross terms; see the module
    docstring), both arguments clipped into the fit's range, floored at 0."""
    x = np.clip(np.asarray(pressure_pa, dtype=float) / BAR, 0.0, ENVELOPE_RANGE[0])
    y = np.clip(np.abs(np.asarray(speed_rad_s, dtype=float)) / RPM, 0.0, ENVELOPE_RANGE[1])
    cross = ENVELOPE[(1, 1)] * x * y + ENVELOPE[(2, 1)] * x * x * y + ENVELOPE[(1, 2)] * x * y * y
    return np.maximum(-cross, 0.0) * LPM


def friction_loop(samples: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (30)-(31) over one period: velocity [m/s] and friction [N] of the sine test."""
    t = np.linspace(0.0, 2.0 * np.pi / FRICTION_W, samples, endpoint=False)
    force = FRICTION_A0 + sum(a * np.cos(k * t * FRICTION_W) + b * np.sin(k * t * FRICTION_W)
                              for k, (a, b) in enumerate(FRICTION_AB, start=1))
    velocity = VELOCITY_A0 + sum(a * np.cos(k * t * VELOCITY_W) + b * np.sin(k * t * VELOCITY_W)
                                 for k, (a, b) in enumerate(VELOCITY_AB, start=1))
    return velocity, force


def friction_table(bins: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """The static friction map [m/s] -> [N] read from the loop of (30)-(31): per velocity
    bin on each side of zero (from FRICTION_RAMP to the loop's largest speed), the mean of
    the samples whose friction opposes the motion; linear through zero below the ramp."""
    v, f = friction_loop()
    vmax = float(np.max(np.abs(v)))
    edges = np.linspace(FRICTION_RAMP, vmax, bins + 1)
    centres, means = [], []
    for sign in (-1.0, 1.0):
        s = sign * v
        opposing = (s > FRICTION_RAMP) & (sign * f < 0.0)
        for lo, hi in zip(edges[:-1], edges[1:]):
            sel = opposing & (s >= lo) & (s < hi)
            if np.any(sel):
                centres.append(sign * float(np.mean(s[sel])))
                means.append(float(np.mean(f[sel])))
    order = np.argsort(centres)
    v_tab, f_tab = np.array(centres)[order], np.array(means)[order]
    # the ramp: from the innermost bin on each side linearly to 0 at rest
    v_tab = np.concatenate(([v_tab[0] * 1.5 if v_tab[0] < -vmax else -vmax * 1.5], v_tab))
    f_tab = np.concatenate(([f_tab[0]], f_tab))
    v_tab = np.append(v_tab, vmax * 1.5)
    f_tab = np.append(f_tab, f_tab[-1])
    inner = np.searchsorted(v_tab, 0.0)
    v_out = np.concatenate((v_tab[:inner], [-FRICTION_RAMP, 0.0, FRICTION_RAMP], v_tab[inner:]))
    f_out = np.concatenate((f_tab[:inner], [f_tab[inner - 1], 0.0, f_tab[inner]], f_tab[inner:]))
    return v_out, f_out
