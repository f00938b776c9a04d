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

    def slope(self, speed: float) -> float:
        """d q_loss / d p [m^3/(s Pa)] at ``speed``."""
        _c0, cp, cpw = self.coefficients
        return cp + cpw * speed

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
    """Flow feed-forward in the spirit of seed 001, with model following.

    Feed-forward: the displacement that delivers the flow the system needs at the
    target pressure, ``alpha_ff = (q_load(p*) + q_loss(p*)) / (D omega / 2 pi)``
    (load flow, pump flow loss; seed 001 sec. 4.2). Reference model: the line volume
    (seed 002 (18)) fed by a plate that follows ``alpha_ff`` at the inner loop's
    bandwidth, ``dalpha_m/dt = w_p (alpha_ff - alpha_m)``,
    ``dp_m/dt = beta/V (alpha_m D omega / 2 pi - q_load(p_m) - q_loss(p_m))``, which
    settles at ``p*``. A PI corrects the plant's departure from that trajectory,
    ``alpha = alpha_ff + PI(p_m - p)``.

    Why not a rate-limited set point with a compression-flow feed-forward: that asks
    the plate to overshoot its final angle during the ramp and come back at its end,
    and on a unit with valve overlap and spool friction the plate sticks on that
    reversal, so the pressure overshoots (1.5-1.8 bar on a 20 bar step, issue 4 notes).
    Here the plate moves one way to its final angle and the pressure rises along the
    line's own response: no reversal, no overshoot.

    Args:
        displacement: full displacement D [m^3/rev]; line_volume [m^3]; bulk_modulus [Pa].
        flow_loss: identified :class:`FlowLossMap`.
        kp, ki: PI on the model-following error [1/Pa, 1/(Pa s)].
        setpoint_rate: rate limit of the target [Pa/s] (inf: none; the reference model
            already shapes the approach).
        plate_bandwidth: the closed inner loop's effective bandwidth in the reference
            model [rad/s] (below its design value: dead band and friction slow it).
        conductance_filter_s: time constant of the load estimate [s].

    The load flow at a pressure comes from the load's orifice conductance
    ``G = q_load / sqrt(p)`` (seed 000 (2)) estimated from the flow meter and the
    pressure: ``q_load(p) = G sqrt(p)``. Feeding the measured flow forward
    directly would close a positive loop (more pressure, more load flow, more
    displacement) that only the lags stop.
    """

    displacement: float
    line_volume: float
    bulk_modulus: float
    flow_loss: FlowLossMap = field(default_factory=FlowLossMap)
    kp: float = 1.0e-7
    ki: float = 2.0e-7
    setpoint_rate: float = math.inf
    plate_bandwidth: float = 12.0
    conductance_filter_s: float = 0.02
    integration_zone: float = 5.0e5
    correction_limit: float = 0.3
    _pid: PID = field(init=False)
    _target: float | None = None
    _p_model: float | None = None
    _alpha_model: float | None = None
    _conductance: float | None = None

    def __post_init__(self) -> None:
        self._pid = PID(self.kp, self.ki, 0.0, -self.correction_limit, self.correction_limit,
                        integration_zone=self.integration_zone)

    def reset(self) -> None:
        self._pid.reset()
        self._target = None
        self._p_model = None
        self._alpha_model = None
        self._conductance = None

    def _demand(self, pressure: float, speed: float) -> float:
        """Flow the bench takes at ``pressure`` [m^3/s]: load throttle and pump flow loss."""
        return self._conductance * math.sqrt(max(pressure, 0.0)) + self.flow_loss(pressure, speed)

    def update(self, p_target: float, measured: dict[str, float], dt: float) -> float:
        p_meas = measured["pump_pressure"]
        if self._target is None:
            self._target = p_meas
        limit = self.setpoint_rate * dt
        self._target += min(max(p_target - self._target, -limit), limit)
        g = measured["load_flow"] / math.sqrt(max(p_meas, 1.0e5))
        self._conductance = g if self._conductance is None else (
            self._conductance + dt / (self.conductance_filter_s + dt) * (g - self._conductance))
        speed = max(measured["drive_speed"], 1.0)
        full_flow = self.displacement * speed / (2.0 * math.pi)  # [m^3/s] at alpha = 1
        alpha_ff = min(max(self._demand(self._target, speed) / full_flow, 0.0), 1.0)
        if self._p_model is None:  # start on the plant's present state
            self._p_model = p_meas
            self._alpha_model = min(max(self._demand(p_meas, speed) / full_flow, 0.0), 1.0)
        # reference model, linearly implicit Euler: stable also near zero pressure, where
        # the orifice's dq/dp = G / (2 sqrt(p)) makes the line's time constant tiny
        self._alpha_model += min(dt * self.plate_bandwidth, 1.0) * (alpha_ff - self._alpha_model)
        k = self.bulk_modulus / self.line_volume  # [Pa/m^3]
        p_m = self._p_model
        slope = self._conductance / (2.0 * math.sqrt(max(p_m, 1.0e4))) + self.flow_loss.slope(speed)  # d demand/dp
        flow = self._alpha_model * full_flow - self._demand(p_m, speed)
        self._p_model = max(p_m + dt * k * flow / (1.0 + dt * k * max(slope, 0.0)), 0.0)
        correction = self._pid.update(self._p_model - p_meas, dt)
        return min(max(alpha_ff + correction, 0.0), 1.0)
