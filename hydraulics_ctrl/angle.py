"""Swash-plate angle control of the EP unit: valve voltage from the displacement
set point. Pure Python; no ROS.

Quantities: normalised displacement ``alpha = tan(phi)/tan(phi_max)`` [1],
coil current [A], voltage [V], pressures [Pa].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from hydraulics_ctrl.pid import PID


@dataclass(frozen=True)
class EPModel:
    """What the model-based controller knows of the unit (nominal parameters)."""

    feedback_spring_rate: float      # c_fb [N/m]
    feedback_radius: float           # r_fb [m]
    centering_spring_rate: float     # c_v [N/m]
    magnet_force_gain: float         # k_m [N/A]
    coil_resistance: float           # R [ohm]
    coil_inductance: float           # L [H]
    swash_max_angle: float           # phi_max [rad]
    pushing_area: float              # A_1 [m^2]
    actuator_radius: float           # r_a [m]
    valve_area_gradient: float       # w [m^2/m]
    valve_discharge_coefficient: float
    density: float                   # [kg/m^3]
    feedback_offset: float = 0.0     # F_0 [N], if known
    swash_min_angle: float = 0.0     # phi_min [rad]; below 0 an over-centre unit (alpha down to its tan ratio)

    @classmethod
    def from_bench(cls, bench: dict) -> EPModel:
        """From a bench file's contents (config/ep_bench/bench.yaml)."""
        p = bench["parameters"]
        return cls(**{name: float(p[name]) for name in cls.__dataclass_fields__ if name in p})

    def angle(self, alpha: float) -> float:
        low = math.tan(self.swash_min_angle) / math.tan(self.swash_max_angle)   # (0.0 for a pump to 0)
        return math.atan(min(max(alpha, low), 1.0) * math.tan(self.swash_max_angle))

    def alpha(self, phi: float) -> float:
        return math.tan(phi) / math.tan(self.swash_max_angle)

    def current_for(self, alpha: float) -> float:
        """Inverse EP map, seed 002 (15): ``i = (c_fb r_fb sin(phi) + F_0) / k_m`` [A]."""
        return (self.feedback_spring_rate * self.feedback_radius * math.sin(self.angle(alpha))
                + self.feedback_offset) / self.magnet_force_gain

    def angle_rate_gain(self, phi: float, pump_pressure: float) -> float:
        """d(dphi/dt)/di of the reduced model [rad/(s A)]: spool (20) quasi-static,
        ``s_v = k_m i / c_0``, valve flow (8) across about half the supply pressure,
        swash (23) ``dphi/dt = cos^2(phi) q_a / (A_1 r_a)``."""
        c0 = self.feedback_spring_rate + self.centering_spring_rate
        dp = max(0.5 * pump_pressure, 1.0e5)
        dq_di = (self.valve_discharge_coefficient * self.valve_area_gradient * math.sqrt(2.0 * dp / self.density)
                 * self.magnet_force_gain / c0)
        return math.cos(phi) ** 2 * dq_di / (self.pushing_area * self.actuator_radius)


@dataclass
class Dither:
    """Sinusoidal dither added to the voltage (seed 002 sec. 4: always on at the rig)."""

    amplitude: float = 0.0   # V
    frequency: float = 100.0  # Hz
    _phase: float = 0.0

    def __call__(self, dt: float) -> float:
        if self.amplitude == 0.0:
            return 0.0
        self._phase = (self._phase + 2.0 * math.pi * self.frequency * dt) % (2.0 * math.pi)
        return self.amplitude * math.sin(self._phase)


class PIDAngleController:
    """Baseline: ``u = PID(alpha_ref - alpha)`` [V] with anti-windup and limits."""

    def __init__(self, swash_max_angle: float, kp: float = 12.0, ki: float = 60.0, kd: float = 0.0,
                 u_min: float = -24.0, u_max: float = 24.0, integration_zone: float = 0.05,
                 dither: Dither | None = None) -> None:
        self.tan_max = math.tan(swash_max_angle)
        self.pid = PID(kp, ki, kd, u_min, u_max, integration_zone=integration_zone)
        self.dither = dither or Dither()

    def reset(self) -> None:
        self.pid.reset()

    def update(self, alpha_ref: float, measured: dict[str, float], dt: float) -> float:
        alpha = math.tan(measured["swash_angle"]) / self.tan_max
        u = self.pid.update(alpha_ref - alpha, dt) + self.dither(dt)
        return min(max(u, self.pid.u_min), self.pid.u_max)


@dataclass
class ModelBasedAngleController:
    """Inverse EP map (seed 002 (15)) as feed-forward, reduced-model feedback.

    The reduced model (seed 002 sec. 3) makes the angle rate proportional to the
    current's departure from the EP map, with a gain that grows with the supply
    pressure (``EPModel.angle_rate_gain``). The feedback divides by that gain, so
    the closed loop has the bandwidth ``bandwidth`` [rad/s] at every pressure; an
    integrator removes what the model leaves out (flow forces, dead band, F_0).
    The current demand becomes a voltage through the coil model (11), ``u = R i``.
    """

    model: EPModel
    bandwidth: float = 60.0          # rad/s, closed-loop angle bandwidth
    integral_gain: float = 8.0       # A/(s), on the alpha error
    integration_zone: float = 0.05   # integrate only within this alpha error
    setpoint_rate: float = math.inf  # 1/s, rate limit of the set point (full stroke in 1/rate s)
    u_min: float = -24.0
    u_max: float = 24.0
    dither: Dither = field(default_factory=Dither)
    _integral: float = 0.0
    _alpha_ref: float | None = None
    _phi_ref: float | None = None

    def reset(self) -> None:
        self._integral = 0.0
        self._alpha_ref = None
        self._phi_ref = None

    def update(self, alpha_target: float, measured: dict[str, float], dt: float) -> float:
        if self._alpha_ref is None:
            self._alpha_ref = alpha_target
        limit = self.setpoint_rate * dt
        self._alpha_ref += min(max(alpha_target - self._alpha_ref, -limit), limit)
        alpha_ref = self._alpha_ref
        phi = measured["swash_angle"]
        phi_ref = self.model.angle(alpha_ref)
        rate_ref = 0.0 if self._phi_ref is None else (phi_ref - self._phi_ref) / dt
        self._phi_ref = phi_ref
        gain = self.model.angle_rate_gain(phi, measured.get("pump_pressure", 1.0e7))
        # reduced model: dphi/dt = gain (i - i_map(phi)); ask for the reference's rate plus
        # a correction at the closed-loop bandwidth
        current = (self.model.current_for(alpha_ref) + (rate_ref + self.bandwidth * (phi_ref - phi)) / gain
                   + self._integral)
        voltage = self.model.coil_resistance * current
        error = alpha_ref - self.model.alpha(phi)
        if abs(error) < self.integration_zone and (
                self.u_min < voltage < self.u_max or (voltage >= self.u_max) == (error < 0)):
            self._integral += self.integral_gain * error * dt
        return min(max(voltage + self.dither(dt), self.u_min), self.u_max)
