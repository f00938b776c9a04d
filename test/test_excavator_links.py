"""The excavator front's planar three-link dynamics (hydraulics_sim.plants.excavator.links)
against physics computed here independently: gravity torques as the gradient of the
potential energy, energy conservation of the free chain, cylinder lever arms as the
derivative of the cylinder lengths, virtual work of the soil force."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydraulics_sim.plants.excavator import links

FRONT = links.Front()
G = FRONT.vector()
POSES = [np.radians(a) for a in ((20.0, -100.0, -50.0), (-10.0, -60.0, -20.0), (35.0, -140.0, -80.0))]


def centres(q: np.ndarray) -> list[np.ndarray]:
    """Each link's centre of mass [m], from the geometry alone."""
    phi = np.cumsum(q)
    joint = np.zeros(2)
    out = []
    for i in range(3):
        e = np.array([math.cos(phi[i]), math.sin(phi[i])])
        out.append(joint + FRONT.coms[i] * e)
        joint = joint + FRONT.lengths[i] * e
    return out


def potential(q: np.ndarray) -> float:
    return sum(m * links.GRAVITY * c[1] for m, c in zip(FRONT.masses, centres(q)))


def kinetic(q: np.ndarray, dq: np.ndarray, h: float = 1e-7) -> float:
    """1/2 sum (m v^2 + I w^2), the velocities by central differences of the positions."""
    before, after = centres(q - h * dq), centres(q + h * dq)
    rates = np.cumsum(dq)
    energy = 0.0
    for i in range(3):
        v = (after[i] - before[i]) / (2 * h)
        inertia = FRONT.masses[i] * FRONT.lengths[i] ** 2 / 12.0
        energy += 0.5 * FRONT.masses[i] * v @ v + 0.5 * inertia * rates[i] ** 2
    return energy


def acceleration(q, dq, tau):
    ddq = np.empty(3)
    links.accelerations(np.asarray(q, float), np.asarray(dq, float), np.asarray(tau, float), G, ddq,
                       links.workspace())
    return ddq


@pytest.mark.parametrize("q", POSES)
def test_the_torques_that_hold_the_front_at_rest_are_the_gradient_of_its_potential_energy(q):
    h = 1e-6
    gravity = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.allclose(acceleration(q, np.zeros(3), gravity), 0.0, atol=1e-6)
    # and without them it falls
    assert np.linalg.norm(acceleration(q, np.zeros(3), np.zeros(3))) > 0.1


def test_the_free_chain_conserves_its_energy():
    """No torques, no soil (the ground far below): kinetic plus potential energy stays what
    it was over 2 s of swinging, to 1e-6 of the energy exchanged."""
    g = G.copy()
    g[links.GROUND] = -100.0
    q0, dq0 = POSES[0], np.array([0.3, -0.5, 0.8])

    def f(t, y):
        ddq = np.empty(3)
        links.accelerations(y[:3], y[3:], np.zeros(3), g, ddq, links.workspace())
        return np.concatenate([y[3:], ddq])

    sol = solve_ivp(f, (0.0, 2.0), np.concatenate([q0, dq0]), method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(0.0, 2.0, 201))
    energy = np.array([kinetic(y[:3], y[3:]) + potential(y[:3]) for y in sol.y.T])
    exchanged = np.ptp([potential(y[:3]) for y in sol.y.T])
    assert exchanged > 1e3                      # it swung: joules moved between the two forms
    assert np.ptp(energy) < 1e-6 * exchanged


@pytest.mark.parametrize("q", POSES)
def test_the_cylinders_lever_arms_are_the_derivatives_of_their_lengths(q):
    lengths, dl = np.empty(3), np.empty((3, 3))
    links.cylinders(q, G, lengths, dl)
    h = 1e-7
    for j in range(3):
        plus, minus, unused = np.empty(3), np.empty(3), np.empty((3, 3))
        links.cylinders(q + h * np.eye(3)[j], G, plus, unused)
        links.cylinders(q - h * np.eye(3)[j], G, minus, unused)
        assert np.allclose(dl[:, j], (plus - minus) / (2 * h), atol=1e-6)
    # each cylinder spans one joint: the boom's the boom's, the arm's the arm's, the bucket's the bucket's
    assert np.allclose(dl - np.diag(np.diag(dl)), 0.0, atol=1e-12)


def test_the_soil_resists_the_tips_motion_only_below_ground():
    """Below ground the soil's joint torques do negative work on the chain's motion (the
    force opposes the tip's velocity); above ground there are none."""
    q, dq = POSES[0], np.array([0.05, -0.2, -0.3])
    x, y = links.tip(q, G)[:2]
    g = G.copy()
    g[links.GROUND] = y + 0.2        # the tip 0.2 m deep
    tau = np.zeros(3)
    magnitude = links.soil_torques(q, dq, g, tau)
    assert magnitude == pytest.approx(g[links.SOIL_STIFFNESS] * 0.2 + g[links.SOIL_DAMPING] * np.linalg.norm(
        np.array(links.tip(q, G)[2:]).reshape(3, 2).T @ dq), rel=1e-9)
    assert tau @ dq < 0.0
    g[links.GROUND] = y - 0.2        # the tip 0.2 m above ground
    tau = np.zeros(3)
    assert links.soil_torques(q, dq, g, tau) == 0.0 and not tau.any()
