"""The smallest physically meaningful bench: a fixed-displacement pump driven at
a speed-controlled shaft speed, feeding a rigid line volume that is loaded by a
proportional throttle valve and protected by a relief valve.

States: line pressure ``p`` [Pa], shaft speed ``omega`` [rad/s].

Equations:
- Pressure build-up in a control volume, seed 000 (SAE 2011-01-2278) Eq. (1),
  with constant density and a rigid volume: ``dp/dt = beta/V * (Q_p - Q_L - Q_r)``
  [Pa/s] (``beta`` [Pa], ``V`` [m^3], flows [m^3/s]).
- Throttle flow, seed 000 Eq. (2) divided by the density:
  ``Q_L = Cd * A_max * u * sqrt(2 |p| / rho) * sign(p)`` [m^3/s], opening ``u`` in [0, 1].
- Ideal pump flow ``Q_p = D * omega / (2 pi)`` [m^3/s], ``D`` in m^3/rev.
- Relief valve, linear above its cracking pressure:
  ``Q_r = G_r * max(p - p_crack, 0)`` [m^3/s] (textbook characteristic).
- Speed-controlled drive as a first-order lag ``d omega/dt = (omega_ref - omega)/tau``.

Integration: backward Euler over each step (L-stable, so the stiff pressure
state is stable at any step), solved exactly: the throttle term is linear in
``s = sqrt(p)``, so each branch of the relief characteristic gives a quadratic.
"""
from __future__ import annotations

import math

import numpy as np


class FixedPumpLine:
    """Fixed pump + line volume + throttle + relief (see module docstring).

    Args:
        params: ``displacement_m3_per_rev``, ``line_volume_m3``, ``bulk_modulus_pa``,
            ``density_kg_m3``, ``discharge_coefficient``, ``load_valve_area_m2``,
            ``relief_crack_pa``, ``relief_gradient_m3_s_pa``, ``drive_time_constant_s``,
            ``initial_pressure_pa``.
    """

    sensor_names = ("pump_pressure", "drive_speed", "pump_flow", "load_flow")
    command_names = ("drive_speed_setpoint", "load_valve_opening", "enable")

    def __init__(self, params: dict) -> None:
        required = ("displacement_m3_per_rev", "line_volume_m3", "bulk_modulus_pa", "density_kg_m3",
                    "discharge_coefficient", "load_valve_area_m2", "relief_crack_pa",
                    "relief_gradient_m3_s_pa", "drive_time_constant_s")
        missing = [k for k in required if k not in params]
        if missing:
            raise ValueError(f"fixed_pump_line: missing parameters {missing}")
        self.p = {k: float(v) for k, v in params.items()}
        for key in required:
            if not self.p[key] > 0:
                raise ValueError(f"fixed_pump_line: {key} must be positive, got {self.p[key]}")
        self.reset()

    def reset(self) -> None:
        self.pressure = self.p.get("initial_pressure_pa", 0.0)
        self.omega = 0.0
        self._pump_flow = 0.0
        self._load_flow = 0.0

    def throttle_coefficient(self, opening: float) -> float:
        """``k`` in ``Q_L = k sqrt(p)`` [m^3/s/Pa^0.5] (seed 000 Eq. (2))."""
        u = min(max(opening, 0.0), 1.0)
        return self.p["discharge_coefficient"] * self.p["load_valve_area_m2"] * u * math.sqrt(
            2.0 / self.p["density_kg_m3"])

    def pump_flow(self, omega: float) -> float:
        return self.p["displacement_m3_per_rev"] * omega / (2.0 * math.pi)

    def relief_flow(self, pressure: float) -> float:
        return self.p["relief_gradient_m3_s_pa"] * max(pressure - self.p["relief_crack_pa"], 0.0)

    def step(self, command: np.ndarray, dt: float) -> None:
        omega_ref, opening, enable = (float(c) for c in command)
        if enable < 0.5:
            omega_ref = 0.0
        # drive lag, backward Euler
        tau = self.p["drive_time_constant_s"]
        self.omega = (self.omega + dt / tau * omega_ref) / (1.0 + dt / tau)
        q_pump = self.pump_flow(self.omega)
        k = self.throttle_coefficient(opening)
        c = dt * self.p["bulk_modulus_pa"] / self.p["line_volume_m3"]
        # backward Euler: p1 = p0 + c (q_pump - k sqrt(p1) - G (p1 - pc)^+), for p1 >= 0
        p0 = max(self.pressure, 0.0)
        p1 = self._solve_quadratic(1.0, c * k, -(p0 + c * q_pump))
        pc, g = self.p["relief_crack_pa"], self.p["relief_gradient_m3_s_pa"]
        if p1 > pc:  # relief branch: (1 + c g) s^2 + c k s - (p0 + c q + c g pc) = 0
            p1 = self._solve_quadratic(1.0 + c * g, c * k, -(p0 + c * q_pump + c * g * pc))
        self.pressure = p1
        self._pump_flow = q_pump
        self._load_flow = k * math.sqrt(p1)

    @staticmethod
    def _solve_quadratic(a: float, b: float, c: float) -> float:
        """Non-negative root s of a s^2 + b s + c = 0 (c <= 0), returned as p = s^2."""
        s = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
        return max(s, 0.0) ** 2

    def sensors(self) -> np.ndarray:
        return np.array([self.pressure, self.omega, self._pump_flow, self._load_flow])
