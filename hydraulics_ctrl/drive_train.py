"""Torque control of seed 002's drive train (issue 28): the driver's torque request at the
wheels turned into the two swash angles and the engine torque. Pure Python; no ROS.

Both laws share the operating strategy (:class:`Strategy`): the secondary takes the
wheels' torque at the pressure it finds (its displacement from the torque, seed 002
(4b), (6)); the pressure set point keeps it near 55 % of its stroke within
[p_min, p_max]; the primary holds that pressure (its flow into the coupling volume,
(18)); the engine holds the primary shaft's speed (16), (17). Braking, the secondary
pumps and the primary's stroke into the high side goes to zero and over centre: at low
speed the units' losses take the power; faster, the primary motors the engine, whose drag
(a negative request) takes it; a pressure cut-off caps the primary's stroke above p_max.

- ``pid``, the cascade baseline: PI on the pressure -> primary displacement, PI on the
  speed -> engine torque, PID angle loops -> valve voltages.
- ``model``, model-based on the reduced model (seed 002 sec. 3): the same loops with the
  model's feed-forward: the primary's displacement from the flow the secondary draws and
  the reference's pressure rate ((9), (18)), the engine's torque from the primary's load
  torque ((4b), (6)), and the reduced-model angle loops (:class:`ModelBasedAngleController`:
  inverse EP map (15) with the swash dynamics (23) inverted).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from hydraulics_ctrl.angle import EPModel, ModelBasedAngleController, PIDAngleController
from hydraulics_ctrl.pid import PID


@dataclass(frozen=True)
class UnitModel:
    """What the torque laws know of a unit (its bench parameters): displacement at full
    stroke [m^3/rev], the torque loss (6) and leakage (9) polynomials."""

    max_displacement: float
    torque_loss: tuple[float, float, float, float]   # c_0 [N m], c_w [N m s], c_p [N m/Pa], c_pw [N m s/Pa]
    leakage: tuple[float, float, float]              # c_p [m^3/(s Pa)], c_pw, c_w

    @classmethod
    def from_bench(cls, bench) -> UnitModel:
        p = bench.parameter_vector()
        from hydraulics_sim.plants.ep_bench.layout import P
        v = 2 * p[P["n_pistons"]] * p[P["piston_pitch_radius"]] * p[P["piston_area"]] * math.tan(p[P["swash_max_angle"]])
        return cls(float(v), tuple(float(p[P[k]]) for k in ("torque_loss_0", "torque_loss_w", "torque_loss_p",
                                                              "torque_loss_pw")),
                   tuple(float(p[P[k]]) for k in ("leak_p", "leak_pw", "leak_w")))

    def loss_torque(self, dp: float, omega: float) -> float:
        c0, cw, cp, cpw = self.torque_loss
        return c0 + cw * omega + cp * dp + cpw * dp * omega

    def leak(self, dp: float, omega: float) -> float:
        cp, cpw, cw = self.leakage
        return cp * dp + cpw * dp * omega + cw * omega


@dataclass
class Strategy:
    """The operating strategy both laws share (SI units)."""

    axle_ratio: float
    low_pressure: float
    secondary: UnitModel
    p_min: float = 1.2e7            # Pa: the EP valves' supply never below this (8 MPa: both laws ~10 % worse)
    p_max: float = 3.0e7            # Pa: the set point's ceiling
    p_limit: float = 3.3e7          # Pa: the cut-off's end, no stroke into the high side (relief at 35 MPa)
    stroke_share: float = 0.55      # the secondary's displacement at the set pressure (0.7: its stroke
                                    # saturated more often in cruise; both laws ~25 % worse)
    engine_speed: float = 160.0     # rad/s, the primary (engine) shaft's set point
    pressure_rate: float = 1.0e8    # Pa/s: the set point's rate limit
    _p_ref: float | None = None

    def secondary_torque(self, wheel_torque: float) -> float:
        """The torque the secondary's shaft takes [N m] for ``wheel_torque`` at the wheels
        (positive: propulsion; the secondary then gives torque, negative)."""
        return -wheel_torque / self.axle_ratio

    def pressure_setpoint(self, wheel_torque: float, dt: float) -> tuple[float, float]:
        """(set point [Pa], its rate [Pa/s]): the secondary near ``stroke_share`` of its
        stroke, within [p_min, p_max], rate limited."""
        need = abs(self.secondary_torque(wheel_torque)) * 2 * math.pi / (self.stroke_share * self.secondary.max_displacement)
        target = min(max(self.low_pressure + need, self.p_min), self.p_max)
        if self._p_ref is None:
            self._p_ref = target
        step = min(max(target - self._p_ref, -self.pressure_rate * dt), self.pressure_rate * dt)
        self._p_ref += step
        return self._p_ref, step / dt

    def secondary_alpha(self, wheel_torque: float, p_h: float, omega_2: float, with_losses: bool) -> float:
        """The secondary's displacement ratio for the torque at the measured pressure, (4b)
        and, ``with_losses``, the loss torque (6) it must also cover."""
        dp = max(p_h - self.low_pressure, 1.0e6)
        torque = self.secondary_torque(wheel_torque)
        if with_losses:
            torque -= self.secondary.loss_torque(dp, omega_2)
        return min(max(2 * math.pi * torque / (self.secondary.max_displacement * dp), -1.0), 1.0)


@dataclass
class DriveTrainTorqueControl:
    """One control cycle per :meth:`command`: wheel torque request [N m] and the sensors
    (``high_pressure``, ``swash_angle_1/2``, ``primary_shaft_speed``,
    ``secondary_shaft_speed``) -> the commands (``valve_voltage_1/2`` [V],
    ``engine_torque_request`` [N m], ``enable``)."""

    kind: str
    strategy: Strategy
    primary: UnitModel
    angle_1: object
    angle_2: object
    pressure: PID
    speed: PID
    coupling_capacitance: float      # V_h / beta [m^3/Pa], (18)
    gear_ratio: float
    torque_min: float = -100.0       # N m: the engine's drag with the fuel off
    torque_max: float = 400.0

    @classmethod
    def from_train(cls, train, kind: str = "model") -> DriveTrainTorqueControl:
        """From a :class:`hydraulics_sim.plants.drive_train.train.DriveTrain` (its nominal
        parameters: what a controller is told)."""
        if kind not in ("pid", "model"):
            raise ValueError(f"controller must be 'pid' or 'model', not {kind!r}")
        t = train.train
        units = [UnitModel.from_bench(b) for b in (train.primary, train.secondary)]
        strategy = Strategy(t["axle_ratio"], t["low_pressure"], units[1])
        models = [EPModel.from_bench({"parameters": dict(b.physics)}) for b in (train.primary, train.secondary)]
        if kind == "model":
            angles = [ModelBasedAngleController(m, bandwidth=40.0, integral_gain=8.0) for m in models]
        else:
            angles = [PIDAngleController(m.swash_max_angle, kp=12.0, ki=100.0, integration_zone=2.0) for m in models]
        # pressure: dp/dt = (V_1 omega_1 / 2 pi) alpha_1 / C; at 160 rad/s, 1.8e9 Pa/s per unit
        # alpha: 8 rad/s of bandwidth (under the angle loops'); speed: D_c1 ~0.51 kg m^2, 4 rad/s
        pressure = PID(4.0e-9, 1.2e-8, u_min=-1.0, u_max=1.0)
        speed = PID(2.0, 2.0, u_min=-100.0, u_max=400.0)
        beta = train.primary.physics["bulk_modulus"]
        return cls(kind, strategy, units[0], angles[0], angles[1], pressure, speed, t["coupling_volume"] / beta,
                   t["gear_ratio"])

    def reset(self) -> None:
        for part in (self.angle_1, self.angle_2, self.pressure, self.speed):
            part.reset()
        self.strategy._p_ref = None

    def command(self, wheel_torque: float, sensors: dict[str, float], dt: float) -> dict[str, float]:
        s = self.strategy
        model = self.kind == "model"
        p_h, omega_1, omega_2 = sensors["high_pressure"], sensors["primary_shaft_speed"], sensors["secondary_shaft_speed"]
        dp = max(p_h - s.low_pressure, 0.0)
        p_ref, p_rate = s.pressure_setpoint(wheel_torque, dt)
        alpha_2 = s.secondary_alpha(wheel_torque, p_h, omega_2, with_losses=model)
        # the primary holds the pressure: (18) with (9): V_1 omega_1 / 2 pi alpha_1 = -q_2 + leaks + C dp_ref/dt
        feedforward = 0.0
        omega_flow = max(omega_1, 20.0) * self.primary.max_displacement / (2 * math.pi)   # [m^3/s per unit alpha]
        if model:
            sec = s.secondary
            q_2 = (sec.max_displacement * math.tan(sensors["swash_angle_2"]) / math.tan(self._phi_max(2))
                   * omega_2 / (2 * math.pi) - sec.leak(dp, omega_2))
            need = -q_2 + self.primary.leak(dp, omega_1) + self.coupling_capacitance * p_rate
            feedforward = need / omega_flow
        alpha_1 = self.pressure.update((p_ref - p_h) * 1.8e9 / (omega_flow / self.coupling_capacitance), dt,
                                       feedforward)
        # the pressure cut-off both laws have (a pump's pressure compensator): above the
        # set point's ceiling the primary's stroke into the high side is capped, to 0 at
        # the limit (then it takes flow out: braking, the engine absorbs it)
        cap = (s.p_limit - p_h) / (s.p_limit - s.p_max)
        if alpha_1 > cap:
            alpha_1 = max(cap, -1.0)
        # the engine holds the primary's speed; model: plus the primary's load torque (4b), (6)
        torque_ff = 0.0
        if model:
            alpha_1_now = math.tan(sensors["swash_angle_1"]) / math.tan(self._phi_max(1))
            torque_ff = (self.primary.max_displacement * alpha_1_now * dp / (2 * math.pi)
                         + self.primary.loss_torque(dp, omega_1)) / self.gear_ratio
        torque = self.speed.update(s.engine_speed - omega_1, dt, torque_ff)
        v_1 = self.angle_1.update(alpha_1, {"swash_angle": sensors["swash_angle_1"], "pump_pressure": p_h}, dt)
        v_2 = self.angle_2.update(alpha_2, {"swash_angle": sensors["swash_angle_2"], "pump_pressure": p_h}, dt)
        return {"valve_voltage_1": v_1, "valve_voltage_2": v_2,
                "engine_torque_request": min(max(torque, self.torque_min), self.torque_max), "enable": 1.0}

    def _phi_max(self, unit: int) -> float:
        angle = self.angle_1 if unit == 1 else self.angle_2
        return angle.model.swash_max_angle if hasattr(angle, "model") else math.atan(angle.tan_max)


class DriveTrainLaw:
    """The drive train's law for :class:`hydraulics_ctrl.loop.ControlLoop` (the controller
    node; ``bench_config:=drive_train/train.yaml signals:=drive_train/signals.yaml``):
    :class:`DriveTrainTorqueControl` of ``kind`` on the file's nominal values, the set
    point ``wheel_torque_setpoint`` [N m]. While the plant side echoes that it is not
    applying commands (``applied_enable`` 0) the law holds every command at 0 and starts
    afresh when it does (as the servo pump's law)."""

    required = ("high_pressure", "swash_angle_1", "swash_angle_2", "primary_shaft_speed", "secondary_shaft_speed")

    def __init__(self, bench: dict, kind: str, mode: str) -> None:
        from hydraulics_sim.plants.drive_train.train import DriveTrain

        if mode != "pressure":   # (the node's default mode; the train has one: wheel torque)
            raise ValueError(f"the drive train has its wheel-torque control only, not mode {mode!r}")
        self.control = DriveTrainTorqueControl.from_train(DriveTrain.from_mapping(bench, "bench_config"), kind)

    def reset(self) -> None:
        self.control.reset()

    def command(self, setpoint: dict[str, float], sensors: dict[str, float], dt: float) -> dict[str, float]:
        if sensors.get("applied_enable", 1.0) < 0.5:
            self.reset()
            return {"valve_voltage_1": 0.0, "valve_voltage_2": 0.0, "engine_torque_request": 0.0}
        command = self.control.command(setpoint["wheel_torque_setpoint"], sensors, dt)
        command.pop("enable")
        return command
