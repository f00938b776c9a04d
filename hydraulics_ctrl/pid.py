"""PID with output limits, anti-windup and a filtered derivative (pure Python)."""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class PID:
    """``u = kp e + ki int(e) + kd de/dt (filtered) + feedforward``, limited to
    ``[u_min, u_max]``. Anti-windup: the integrator is frozen while the output is
    saturated in the direction the error would push it (conditional integration).

    Args:
        kp, ki, kd: gains in output units per error unit (per s, s).
        u_min, u_max: output limits.
        derivative_tau: time constant of the first-order derivative filter [s].
        integration_zone: integrate only while ``|error|`` is below this (large
            steps then do not wind the integrator up and overshoot).
    """

    kp: float
    ki: float
    kd: float = 0.0
    u_min: float = -math.inf
    u_max: float = math.inf
    derivative_tau: float = 0.002
    integration_zone: float = math.inf
    integral: float = 0.0
    _last_error: float | None = None
    _derivative: float = 0.0

    def reset(self, integral: float = 0.0) -> None:
        self.integral = integral
        self._last_error = None
        self._derivative = 0.0

    def update(self, error: float, dt: float, feedforward: float = 0.0) -> float:
        if not math.isfinite(error):
            raise ValueError("PID error is not finite")
        if self._last_error is not None and self.kd:
            raw = (error - self._last_error) / dt
            alpha = dt / (self.derivative_tau + dt)
            self._derivative += alpha * (raw - self._derivative)
        self._last_error = error
        unclamped = feedforward + self.kp * error + self.ki * self.integral + self.kd * self._derivative
        saturated_high = unclamped >= self.u_max and error > 0
        saturated_low = unclamped <= self.u_min and error < 0
        if not (saturated_high or saturated_low) and abs(error) < self.integration_zone:
            self.integral += error * dt
        u = feedforward + self.kp * error + self.ki * self.integral + self.kd * self._derivative
        return min(max(u, self.u_min), self.u_max)
