"""The hybrid-stop reference integrator (hydraulics_sim.reference.StopIntegrator) on bodies
whose motion is known in closed form: a mass pushed by a constant force onto its stop
(inelastic contact, then at rest on it, then off it when the force turns), and a
first-order stop (a rate-driven position, no velocity state)."""
from __future__ import annotations

import numpy as np
import pytest

from hydraulics_sim.reference import StopIntegrator

DT = 1e-3
LOW, HIGH = -1.0, 0.1      # stops [m]
MASS = 2.0                 # [kg]


def mass_rhs(t, x, u, p, out):
    """x = (position [m], velocity [m/s]); u[0] the force [N] (the stops are the integrator's)."""
    out[0] = x[1]
    out[1] = u[0] / MASS


def mass_jacobian(t, x, u, p, f0, jac, s1, s2):
    jac[:] = [[0.0, 1.0], [0.0, 0.0]]


def mass_held(x, dx, p, k):
    """On a stop with the acceleration into it: the stop's reaction holds it."""
    return (x[0] >= HIGH and dx[1] > 0.0) or (x[0] <= LOW and dx[1] < 0.0)


def test_a_pushed_mass_meets_its_stop_rests_on_it_and_leaves_when_the_force_turns():
    force = 1.0
    integrator = StopIntegrator(mass_rhs, mass_jacobian, mass_held, np.zeros(1), [(0, 1, LOW, HIGH)], [False], 2,
                                DT, 1e-10, 1e-12)
    y = np.zeros(2)
    a = force / MASS
    t_contact = np.sqrt(2 * HIGH / a)          # 0.632 s
    t_turn = 1.0
    positions, velocities = [], []
    for k in range(1300):
        y = integrator.step(y, np.array([force if k * DT < t_turn else -force]), k * DT)
        positions.append(y[0])
        velocities.append(y[1])
    t = (np.arange(1300) + 1) * DT
    expected = np.where(t < t_contact, 0.5 * a * t ** 2, HIGH)
    expected = np.where(t > t_turn, HIGH - 0.5 * a * (t - t_turn) ** 2, expected)
    np.testing.assert_allclose(positions, expected, atol=1e-7)
    # inelastic: at rest on the stop between contact and the turn, no bounce, no creep past it
    on_stop = (t > t_contact + DT) & (t <= t_turn)
    assert np.all(np.array(positions)[on_stop] == HIGH) and np.all(np.array(velocities)[on_stop] == 0.0)
    assert max(positions) <= HIGH
    assert velocities[-1] == pytest.approx(-a * (t[-1] - t_turn), abs=1e-7)


def rate_rhs(t, x, u, p, out):
    """A first-order stop: the position moves at the rate u[0] [m/s]; x[1] is a dummy."""
    out[0] = u[0]
    out[1] = 0.0


def rate_held(x, dx, p, k):
    return (x[0] >= HIGH and dx[0] > 0.0) or (x[0] <= LOW and dx[0] < 0.0)


def test_a_first_order_stop_holds_while_the_rate_pushes_into_it_and_releases_when_it_turns():
    integrator = StopIntegrator(rate_rhs, mass_jacobian, rate_held, np.zeros(1), [(0, 1, LOW, HIGH)], [True], 2,
                                DT, 1e-10, 1e-12)
    y = np.zeros(2)
    positions = []
    for k in range(400):
        y = integrator.step(y, np.array([0.5 if k < 300 else -0.5]), k * DT)
        positions.append(y[0])
    t = (np.arange(400) + 1) * DT
    expected = np.minimum(0.5 * t, HIGH)                    # at the stop from 0.2 s
    expected = np.where(t > 0.3, HIGH - 0.5 * (t - 0.3), expected)
    np.testing.assert_allclose(positions, expected, atol=1e-9)
