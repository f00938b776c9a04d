"""Pump pressure control (outer loop): displacement set point from the pressure
set point. Pure Python; no ROS. Pressures [Pa], flows [m^3/s], speed [rad/s].
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hydraulics_ctrl.pid import PID


class PIDPressureController:
    """Baseline: ``alpha_ref = PID(p_ref - p)``, limited to [0, 1] (gains per Pa)."""

    def __init__(self, kp: float = 2.0e-8, ki: float = 1.0e-6, kd: float = 0.0,
                 integration_zone: float = 2.0e6) -> None:
        self.pid = PID(kp, ki, kd, 0.0, 1.0, integration_zone=integration_zone)

    def reset(self) -> None:
        self.pid.reset()

    def update(self, p_ref: float, measured: dict[str, float], dt: float) -> float:
        return self.pid.update(p_ref - measured["pump_pressure"], dt)


@dataclass
class FlowLossMap:
    """The pump's flow loss ``q_loss = c0 + c_p p + c_pw p omega`` [m^3/s] (dead zone and
    leakage rising with pressure, as seed 001 sec. 4.2.2 maps them), identified from data."""

    coefficients: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __call__(self, pressure: float, speed: float) -> float:
        c0, cp, cpw = self.coefficients
        return c0 + cp * pressure + cpw * pressure * speed

    @classmethod
    def identify(cls, pressure: Sequence[float], speed: Sequence[float], alpha: Sequence[float],
                 flow: Sequence[float], displacement: float) -> FlowLossMap:
        """Least squares on steady samples: ``ideal(alpha, omega) - measured flow``.
        Data at one speed cannot separate ``c_p`` from ``c_pw``: then ``c_pw = 0``."""
        p, w, a, q = (np.asarray(x, dtype=float) for x in (pressure, speed, alpha, flow))
        ideal = displacement * a * w / (2.0 * math.pi)
        one_speed = np.ptp(w) < 0.05 * max(float(np.mean(np.abs(w))), 1e-9)
        columns = [np.ones_like(p), p] if one_speed else [np.ones_like(p), p, p * w]
        coefficients, *_ = np.linalg.lstsq(np.column_stack(columns), ideal - q, rcond=None)
        c = [float(x) for x in coefficients] + ([0.0] if one_speed else [])
        return cls((c[0], c[1], c[2]))


@dataclass
class ModelBasedPressureController:
    """Flow feed-forward in the spirit of seed 001: the flow the system needs now,
    ``q = q_load(p_ref) + q_loss(p_ref) + V/beta dp_ref/dt``, turned into a
    displacement ``alpha_ff = q / (D omega / 2 pi)``, plus a PI correction on the
    pressure error. The set point is rate-limited so that the compression flow
    it asks for stays within what the pump can give (no overshoot).

    Args:
        displacement: full displacement D [m^3/rev]; line_volume [m^3]; bulk_modulus [Pa].
        flow_loss: identified :class:`FlowLossMap`.
        kp, ki: PI on the pressure error [1/Pa, 1/(Pa s)].
        setpoint_rate: set-point rate limit [Pa/s].
        conductance_filter_s: time constant of the load estimate [s].

    The load flow at the set point comes from the load's orifice conductance
    ``G = q_load / sqrt(p)`` (seed 000 (2)) estimated from the flow meter and the
    pressure: ``q_load(p_ref) = G sqrt(p_ref)``. Feeding the measured flow forward
    directly would close a positive loop (more pressure, more load flow, more
    displacement) that only the lags stop.
    """

    displacement: float
    line_volume: float
    bulk_modulus: float
    flow_loss: FlowLossMap = field(default_factory=FlowLossMap)
    kp: float = 2.0e-8
    ki: float = 1.0e-7
    setpoint_rate: float = 1.0e7
    conductance_filter_s: float = 0.02
    integration_zone: float = 5.0e5
    correction_limit: float = 0.3
    _pid: PID = field(init=False)
    _p_ref: float | None = None
    _conductance: float | None = None

    def __post_init__(self) -> None:
        self._pid = PID(self.kp, self.ki, 0.0, -self.correction_limit, self.correction_limit,
                        integration_zone=self.integration_zone)

    def reset(self) -> None:
        self._pid.reset()
        self._p_ref = None
        self._conductance = None

    def update(self, p_target: float, measured: dict[str, float], dt: float) -> float:
        if self._p_ref is None:
            self._p_ref = measured["pump_pressure"]
        step = min(max(p_target - self._p_ref, -self.setpoint_rate * dt), self.setpoint_rate * dt)
        self._p_ref += step
        dp_ref = step / dt
        p_meas = max(measured["pump_pressure"], 1.0e5)
        g = measured["load_flow"] / math.sqrt(p_meas)
        self._conductance = g if self._conductance is None else (
            self._conductance + dt / (self.conductance_filter_s + dt) * (g - self._conductance))
        speed = max(measured["drive_speed"], 1.0)
        q_load = self._conductance * math.sqrt(max(self._p_ref, 0.0))
        needed = q_load + self.flow_loss(self._p_ref, speed) + self.line_volume / self.bulk_modulus * dp_ref
        alpha_ff = needed / (self.displacement * speed / (2.0 * math.pi))
        # no integration while the set point ramps: the inner loop's lag would wind it up
        saved = self._pid.integral
        correction = self._pid.update(self._p_ref - measured["pump_pressure"], dt)
        if step != 0.0:
            self._pid.integral = saved
        return min(max(alpha_ff + correction, 0.0), 1.0)
