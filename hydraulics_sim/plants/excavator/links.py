"""Seed 000's excavator front as a planar three-link chain (boom, arm, bucket) driven by the
three cylinders: the paper's 2D kinematics and rigid-body dynamics (its AMESim Planar
Mechanics model, Fig. 11), with gravity and a soil resistance on the bucket's tip while it
penetrates (the paper's impulse-like digging force, after its reference [5]).

Equations (SI units; angles in rad, counter-clockwise, x forward, y up):

- joint angles q = (q1 boom against the horizontal, q2 arm against the boom, q3 bucket
  against the arm); absolute angles phi_i = q1 + ... + q_i;
- Euler-Lagrange for the chain: M(q) q'' + h(q, q') + G(q) = tau, with
  M = sum_i m_i J_i^T J_i + I_i e_i e_i^T (J_i the Jacobian of link i's centre of mass,
  e_i = (1 .. 1, 0 ..) its angular rate's), h = sum_i m_i J_i^T a_i, a_i the centripetal
  part of the centre of mass' acceleration (J_i' q'), G = sum_i m_i g J_i^T (0, 1);
- a cylinder between point A (on the body before) and point B (on the body it drives) has
  the length l_k(q) = |r_B - r_A|; its rod moves at l_k' = (dl_k/dq) q' and its force F_k
  acts on the joints as tau = (dl_k/dq)^T F_k (virtual work);
- the soil: with the tip at depth d below ground, F = -(k_s d + c_s |v|) v / |v| against the
  tip's velocity v, on the joints as J_tip^T F.

The geometry is a 20-ton class machine's in round numbers (chosen: the seed gives none),
with the bucket driven directly (no four-bar linkage): boom 5.7 m, arm 2.9 m, bucket 1.5 m,
masses 1800 / 900 / 700 kg.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from hydraulics_sim.compiled import JIT

GRAVITY = 9.81

# the geometry vector g
LINK_LENGTH = 0        # 3: boom, arm, bucket [m]
COM = 3                # 3: each link's centre of mass along it from its joint [m]
MASS = 6               # 3 [kg]
INERTIA = 9            # 3: about the centre of mass [kg m^2]
CYL_A = 12             # 6: the cylinders' base points (x, y): the boom's in the world, the
                       #    arm's in the boom's frame, the bucket's in the arm's
CYL_B = 18             # 6: their rod points: in the boom's, the arm's, the bucket's frame
CYL_MIN = 24           # 3: each cylinder's length fully retracted [m]
GROUND = 27            # the ground's height [m] (the boom's pivot at 0)
SOIL_STIFFNESS = 28    # k_s [N/m]
SOIL_DAMPING = 29      # c_s [N s/m]
N_GEOMETRY = 30


@nb.njit(**JIT)
def _rot(c, s, x, y):
    """(x, y) turned by the angle of cosine ``c`` and sine ``s``."""
    return c * x - s * y, s * x + c * y


@nb.njit(**JIT)
def cylinders(q, g, lengths, dl):
    """The three cylinders' lengths [m] into ``lengths`` and dl_k/dq_j [m/rad] into the
    (3, 3) ``dl``. A point on body i moves with joint j <= i as z x (r - o_j)."""
    phi1 = q[0]
    phi2 = phi1 + q[1]
    phi3 = phi2 + q[2]
    cos = (math.cos(phi1), math.cos(phi2), math.cos(phi3))
    sin = (math.sin(phi1), math.sin(phi2), math.sin(phi3))
    o2x, o2y = g[LINK_LENGTH] * cos[0], g[LINK_LENGTH] * sin[0]
    o3x, o3y = o2x + g[LINK_LENGTH + 1] * cos[1], o2y + g[LINK_LENGTH + 1] * sin[1]
    origins_x = (0.0, o2x, o3x)
    origins_y = (0.0, o2y, o3y)
    for k in range(3):
        # A on body k-1 (the world for the boom), B on body k; bodies indexed 0..2
        if k == 0:
            ax, ay = g[CYL_A], g[CYL_A + 1]
        else:
            ax, ay = _rot(cos[k - 1], sin[k - 1], g[CYL_A + 2 * k], g[CYL_A + 2 * k + 1])
            ax += origins_x[k - 1]
            ay += origins_y[k - 1]
        bx, by = _rot(cos[k], sin[k], g[CYL_B + 2 * k], g[CYL_B + 2 * k + 1])
        bx += origins_x[k]
        by += origins_y[k]
        dx, dy = bx - ax, by - ay
        length = math.sqrt(dx * dx + dy * dy)
        lengths[k] = length
        ux, uy = dx / length, dy / length
        for j in range(3):
            # d(r_B - r_A)/dq_j: B moves with every joint j <= k, A with every j <= k - 1
            vx = vy = 0.0
            if j <= k:
                vx += -(by - origins_y[j])
                vy += bx - origins_x[j]
            if j <= k - 1:
                vx -= -(ay - origins_y[j])
                vy -= ax - origins_x[j]
            dl[k, j] = ux * vx + uy * vy


@nb.njit(**JIT)
def tip(q, g):
    """The bucket's tip (x, y) [m] and its Jacobian (3 columns of (dx, dy)/dq_j)."""
    phi1 = q[0]
    phi2 = phi1 + q[1]
    phi3 = phi2 + q[2]
    l1, l2, l3 = g[LINK_LENGTH], g[LINK_LENGTH + 1], g[LINK_LENGTH + 2]
    x = l1 * math.cos(phi1) + l2 * math.cos(phi2) + l3 * math.cos(phi3)
    y = l1 * math.sin(phi1) + l2 * math.sin(phi2) + l3 * math.sin(phi3)
    j3x, j3y = -l3 * math.sin(phi3), l3 * math.cos(phi3)
    j2x, j2y = j3x - l2 * math.sin(phi2), j3y + l2 * math.cos(phi2)
    j1x, j1y = j2x - l1 * math.sin(phi1), j2y + l1 * math.cos(phi1)
    return x, y, j1x, j1y, j2x, j2y, j3x, j3y


@nb.njit(**JIT)
def accelerations(q, dq, tau, g, ddq, work):
    """q'' [rad/s^2] into ``ddq`` from the joint torques ``tau`` [N m]: Euler-Lagrange with
    M, h and G as in the module docstring, solved by Gaussian elimination (3 x 3).
    ``work``: (5, 4) scratch (:func:`workspace`); rows 0-2 hold [M | rhs], rows 3-4 a
    centre of mass' Jacobian (x, y)."""
    phi1 = q[0]
    phi2 = phi1 + q[1]
    phi3 = phi2 + q[2]
    cos = (math.cos(phi1), math.cos(phi2), math.cos(phi3))   # once each: ~10 ns a call
    sin = (math.sin(phi1), math.sin(phi2), math.sin(phi3))
    w = (dq[0], dq[0] + dq[1], dq[0] + dq[1] + dq[2])
    m = work
    for j in range(3):
        for k in range(3):
            m[j, k] = 0.0
        m[j, 3] = tau[j]
    for i in range(3):
        # centre of mass of link i: sum_{k<i} L_k e(phi_k) + c_i e(phi_i)
        for j in range(3):
            m[3, j] = 0.0   # d x_i / d q_j
            m[4, j] = 0.0   # d y_i / d q_j
        ax = ay = 0.0
        for k in range(i + 1):
            r = g[COM + i] if k == i else g[LINK_LENGTH + k]
            c, s = cos[k], sin[k]
            for j in range(k + 1):          # link k's angle phi_k moves with every joint j <= k
                m[3, j] += -r * s
                m[4, j] += r * c
            ax += -r * w[k] * w[k] * c      # centripetal acceleration (J' q')
            ay += -r * w[k] * w[k] * s
        mi = g[MASS + i]
        for a in range(3):
            for b in range(3):
                m[a, b] += mi * (m[3, a] * m[3, b] + m[4, a] * m[4, b])
                if a <= i and b <= i:
                    m[a, b] += g[INERTIA + i]
            m[a, 3] -= mi * (m[3, a] * ax + m[4, a] * ay) + mi * GRAVITY * m[4, a]
    for col in range(3):   # M is symmetric positive definite: no pivoting needed
        for row in range(col + 1, 3):
            f = m[row, col] / m[col, col]
            for k in range(col, 4):
                m[row, k] -= f * m[col, k]
    for row in range(2, -1, -1):
        acc = m[row, 3]
        for k in range(row + 1, 3):
            acc -= m[row, k] * ddq[k]
        ddq[row] = acc / m[row, row]


def workspace() -> np.ndarray:
    """The scratch :func:`accelerations` needs."""
    return np.empty((5, 4))


@nb.njit(**JIT)
def soil_torques(q, dq, g, tau):
    """Adds the soil's resistance on the tip while it is below ground to ``tau`` [N m];
    returns the force's magnitude [N]."""
    x, y, j1x, j1y, j2x, j2y, j3x, j3y = tip(q, g)
    depth = g[GROUND] - y
    if depth <= 0.0:
        return 0.0
    vx = j1x * dq[0] + j2x * dq[1] + j3x * dq[2]
    vy = j1y * dq[0] + j2y * dq[1] + j3y * dq[2]
    speed = math.sqrt(vx * vx + vy * vy)
    magnitude = g[SOIL_STIFFNESS] * depth + g[SOIL_DAMPING] * speed
    # against the motion, smoothly to zero at rest (over 1 mm/s)
    fx = -magnitude * vx / max(speed, 1e-3)
    fy = -magnitude * vy / max(speed, 1e-3)
    tau[0] += j1x * fx + j1y * fy
    tau[1] += j2x * fx + j2y * fy
    tau[2] += j3x * fx + j3y * fy
    return magnitude


@dataclass(frozen=True)
class Front:
    """The excavator's front in round numbers of a 20-ton class machine (see the module)."""

    lengths: tuple = (5.7, 2.9, 1.5)
    coms: tuple = (2.6, 1.2, 0.8)
    masses: tuple = (1800.0, 900.0, 700.0)
    base: tuple = (0.4, -1.3)                  # the boom cylinder's foot on the upper structure
    boom_rod: tuple = (2.3, -0.4)              # its rod eye on the boom
    arm_base: tuple = (2.6, 0.55)              # the arm cylinder's foot on top of the boom
    arm_rod: tuple = (-0.6, 0.35)              # its rod eye on the arm's tail, behind the arm pivot
    bucket_base: tuple = (0.3, 0.45)           # the bucket cylinder's foot on the arm
    bucket_rod: tuple = (-0.15, 0.35)          # its rod eye on the bucket, directly (no four-bar)
    retracted: tuple = (1.65, 2.80, 2.43)      # each cylinder's length fully retracted [m]
    ground: float = -2.0                       # the ground 2 m below the boom's pivot (the bucket's tip starts 5.5 cm in it)
    soil_stiffness: float = 2.0e5              # N/m of depth
    soil_damping: float = 2.0e4                # N s/m
    strokes: tuple = field(default=(1.3, 1.1, 0.55))   # the cylinders' strokes for this geometry [m]

    def vector(self) -> np.ndarray:
        g = np.zeros(N_GEOMETRY)
        g[LINK_LENGTH:LINK_LENGTH + 3] = self.lengths
        g[COM:COM + 3] = self.coms
        g[MASS:MASS + 3] = self.masses
        g[INERTIA:INERTIA + 3] = [m * length ** 2 / 12.0 for m, length in zip(self.masses, self.lengths)]
        g[CYL_A:CYL_A + 6] = (*self.base, *self.arm_base, *self.bucket_base)
        g[CYL_B:CYL_B + 6] = (*self.boom_rod, *self.arm_rod, *self.bucket_rod)
        g[CYL_MIN:CYL_MIN + 3] = self.retracted
        g[GROUND], g[SOIL_STIFFNESS], g[SOIL_DAMPING] = self.ground, self.soil_stiffness, self.soil_damping
        return g
