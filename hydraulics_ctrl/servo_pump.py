"""Cylinder-pressure control of the servo pump (seed 001, ESPCS) through the motor's
speed set point: the PID baseline and the paper's compound control (ROS-free cores).

Both take the same shaped reference: the set point limited in rate (``ramp_pa_s``), so
that a step asks no infinite flow; each call gets the measured chamber pressures and
the motor speed, and returns the speed set point [rad/s].

- :class:`PIDServoPump`: PID on ``p_1* - p_1`` alone.
- :class:`CompoundServoPump`: seed 001 sec. 1 and 4.2.5, "a mechanism prediction model
  combined with the experimental mapping model": the flow the system needs at the
  reference, predicted from the model (the pump's and the cylinder's leakage at the
  reference pressure, the compression ``C_h dp*/dt`` of the chamber and the spring load,
  sec. 3.2-3.5), turned into speed, plus the speed the dead-zone map (28) and the flow
  envelope (29) say the pump loses there; the PID corrects what is left.
  Beyond the paper: an adaptive leakage estimate (``adapt``): the pump's leakage
  coefficient is updated from the PID's integral share, which at a steady pressure is
  the flow the model misses; so the feed-forward holds when the pump wears (the
  integral then returns to zero instead of carrying the worn pump's leakage).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hydraulics_ctrl.pid import PID


@dataclass
class Reference:
    """The set point limited in rate [Pa/s]: value and slope of the shaped reference."""

    ramp_pa_s: float
    value: float | None = None
    slope: float = 0.0

    def update(self, setpoint: float, dt: float) -> tuple[float, float]:
        if self.value is None:
            self.value = setpoint
        step = min(max(setpoint - self.value, -self.ramp_pa_s * dt), self.ramp_pa_s * dt)
        self.value += step
        self.slope = step / dt
        return self.value, self.slope


@dataclass
class PIDServoPump:
    """PID from cylinder pressure error [Pa] to motor speed set point [rad/s]."""

    kp: float
    ki: float
    kd: float = 0.0
    max_speed: float = 314.0
    ramp_pa_s: float = 5.0e6
    pid: PID = field(init=False)
    reference: Reference = field(init=False)

    def __post_init__(self) -> None:
        self.pid = PID(self.kp, self.ki, self.kd, -self.max_speed, self.max_speed, derivative_tau=0.005)
        self.reference = Reference(self.ramp_pa_s)

    def feedforward(self, p_ref: float, slope: float, measured: dict[str, float]) -> float:
        return 0.0

    def update(self, setpoint: float, measured: dict[str, float], dt: float) -> float:
        if self.reference.value is None:   # the ramp starts from where the rig is
            self.reference.value = measured["cylinder_pressure_1"]
        p_ref, slope = self.reference.update(setpoint, dt)
        error = p_ref - measured["cylinder_pressure_1"]
        return self.pid.update(error, dt, self.feedforward(p_ref, slope, measured))


@dataclass
class ServoPumpModel:
    """What the compound controller knows of the plant (a bench file's nominal values and
    its maps, sec. 3-4 of seed 001): enough to predict the flow a reference pressure needs.
    Its piston is a model too (Eq. (25) with the friction map (30)-(31)), driven by the
    reference pressure: the flow into chamber 1 is ``A_1 v`` of that model piston plus the
    oil's compression ``V_1/beta dp*/dt`` (a spring-load compliance alone, ``A_1^2/K``,
    mispredicts it while the friction holds the piston)."""

    displacement: float          # [m^3/rev]
    pump_leakage: float          # C_l [m^3/(s Pa)]
    cylinder_internal: float     # C_ip
    cylinder_external: float     # C_ep
    oil_capacitance: float       # V_1/beta [m^3/Pa] at the piston's start
    piston_area: float
    annulus_area: float
    mass: float
    stiffness: float
    damping: float
    hold_p: np.ndarray           # the dead-zone map's hold speed over pressure (maps.hold_speed_table)
    hold_forward: np.ndarray
    friction_v: np.ndarray       # the friction map (maps.friction_table) times its scale
    friction_f: np.ndarray
    dead_zone: float = 1.0
    envelope: float = 1.0
    x: float | None = None
    v: float = 0.0

    @classmethod
    def from_bench(cls, bench) -> ServoPumpModel:
        """From a :class:`hydraulics_sim.plants.espcs.bench.ESPCSBench`: its nominal values
        and the maps of the effects it has on, at their sizes (what the controller is
        designed with, not what the rig has)."""
        from hydraulics_sim.plants.espcs import maps as espcs_maps

        p = bench.physics
        grid, forward, _reverse = espcs_maps.hold_speed_table()
        fv, ff = espcs_maps.friction_table()
        on = lambda name, key: bench.effect_values(name)[key]   # noqa: E731 (neutral when off)
        volume = p["dead_volume_1_m3"] + p["port_volume_m3"]
        return cls(p["displacement_m3_per_rev"], p["pump_leakage_coefficient_m3_s_pa"],
                   p["cylinder_internal_leakage_m3_s_pa"], p["cylinder_external_leakage_m3_s_pa"],
                   volume / p["bulk_modulus_pa"], p["piston_area_m2"], p["annulus_area_m2"], p["moving_mass_kg"],
                   p["load_stiffness_n_m"], p["load_damping_n_s_m"], grid, forward, fv,
                   ff * on("cylinder_friction", "friction_scale"), on("pump_dead_zone", "dead_zone_scale"),
                   on("flow_envelope", "envelope_scale"))

    def piston_velocity(self, p_ref: float, p_2: float, position: float, dt: float) -> float:
        """The model piston's velocity [m/s] after ``dt`` under the reference pressure
        (semi-implicit in the friction map's slope, as the plant's piston)."""
        if self.x is None:
            self.x = position
        force = self.piston_area * p_ref - self.annulus_area * p_2 - self.stiffness * self.x - self.damping * self.v
        force += float(np.interp(self.v, self.friction_v, self.friction_f))
        slope = (float(np.interp(self.v + 1e-4, self.friction_v, self.friction_f))
                 - float(np.interp(self.v - 1e-4, self.friction_v, self.friction_f))) / 2e-4
        self.v += dt * force / (self.mass + dt * (self.damping + max(-slope, 0.0)))
        self.x = max(self.x + dt * self.v, 0.0)
        return self.v

    def speed_for(self, p_ref: float, slope: float, p_low: float, pump_leakage: float, velocity: float) -> float:
        """The motor speed [rad/s] that delivers the flow the reference needs (module docstring)."""
        from hydraulics_sim.plants.espcs import maps as espcs_maps

        dp = max(p_ref - p_low, 0.0)
        flow = (pump_leakage * dp + self.cylinder_internal * dp + self.cylinder_external * p_ref
                + self.oil_capacitance * slope + self.piston_area * velocity)
        d = self.displacement / (2.0 * math.pi)
        if self.dead_zone:   # (28): the speed the map holds dp with, beyond the laminar gaps
            flow += self.dead_zone * max(d * float(np.interp(dp, self.hold_p, self.hold_forward))
                                         - self.pump_leakage * dp, 0.0)
        speed = flow / d
        if self.envelope and speed > 0.0:   # (29): the speed-dependent loss at that speed, once
            speed += self.envelope * float(espcs_maps.envelope_loss(dp, speed)) / d
        return speed


@dataclass
class CompoundServoPump(PIDServoPump):
    """Model feed-forward plus PID (module docstring). ``adapt`` [1/s]: the rate at which
    the integral's steady share moves into the leakage estimate (0: the paper's compound
    control, the model's leakage fixed), from ``settle_s`` after the reference stopped
    moving (before that the integral still holds the ramp's transient, not a leak)."""

    model: ServoPumpModel | None = None
    adapt: float = 0.0
    settle_s: float = 1.0
    leakage: float = field(init=False, default=0.0)
    still_s: float = field(init=False, default=0.0)
    dt: float = field(init=False, default=1e-3)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.model is None:
            raise ValueError("CompoundServoPump needs a ServoPumpModel")
        self.model = replace(self.model, x=None, v=0.0)   # its own model piston, at rest
        self.leakage = self.model.pump_leakage

    def feedforward(self, p_ref: float, slope: float, measured: dict[str, float]) -> float:
        p_low = measured["cylinder_pressure_2"]
        velocity = self.model.piston_velocity(p_ref, p_low, measured["cylinder_position"], self.dt)
        return self.model.speed_for(p_ref, slope, p_low, self.leakage, velocity)

    def update(self, setpoint: float, measured: dict[str, float], dt: float) -> float:
        self.dt = dt
        u = super().update(setpoint, measured, dt)
        p_ref = self.reference.value
        dp = p_ref - measured.get("cylinder_pressure_2", 0.0)
        self.still_s = self.still_s + dt if self.reference.slope == 0.0 else 0.0
        if self.adapt > 0.0 and self.still_s > self.settle_s and dp > 1.0e6:
            # the integral's speed is flow the model misses: move a share of it into the
            # leakage estimate, and out of the integral, so the output stays continuous
            share = self.adapt * dt * self.ki * self.pid.integral       # [rad/s]
            flow = share * self.model.displacement / (2.0 * math.pi)
            new = min(max(self.leakage + flow / dp, 0.5 * self.model.pump_leakage), 4.0 * self.model.pump_leakage)
            moved = (new - self.leakage) * dp * 2.0 * math.pi / self.model.displacement
            self.leakage = new
            self.pid.integral -= moved / self.ki
        return u


# --- the documented scenario (seed 001 sec. 4.2.5: pressure set-point steps; the paper's
# set points, loads and durations did not survive in its text, so these are ours) ---
LEVELS_PA = (3.0e6, 5.0e6, 8.0e6, 6.0e6, 4.0e6, 2.0e6)   # chamber-1 set points, from 1 MPa at rest
HOLD_S = 5.0                 # each level held [s]
RAMP_PA_S = 5.0e6            # the shaped reference's rate limit, both controllers
NOISE_PA = 5.0e3             # pressure transducers' white noise, rms (0.02 % of a 25 MPa range)
SETTLE_S = 1.0               # the steady band starts this long after the reference arrives
PID_GAINS = (1.2e-4, 9.0e-4)  # [rad/s per Pa, rad/s per Pa s]: 30 rad/s crossover on the
                              # bench file's chamber and spring load (C_h = 5e-12 m^3/Pa)


def controllers(bench, adapt: float = 0.5) -> dict:
    """The three controllers of the comparison, designed on ``bench``'s nominal values."""
    kp, ki = PID_GAINS
    model = ServoPumpModel.from_bench(bench)
    return {"pid": PIDServoPump(kp, ki, ramp_pa_s=RAMP_PA_S),
            "compound": CompoundServoPump(kp, ki, ramp_pa_s=RAMP_PA_S, model=model),
            "compound_adaptive": CompoundServoPump(kp, ki, ramp_pa_s=RAMP_PA_S, model=model, adapt=adapt)}


def pressure_steps(controller: PIDServoPump, plant, seed: int = 0, dt: float = 1e-3,
                   levels: tuple[float, ...] = LEVELS_PA, hold_s: float = HOLD_S) -> dict:
    """Run the scenario on ``plant`` (an :class:`hydraulics_sim.plants.espcs.plant.ESPCSPlant`)
    with noisy chamber pressures, and score it:

    - ``accuracy_mpa``: the pressure-following accuracy, max |p_1 - p*| of the true chamber
      pressure against the shaped reference over the run after its first 0.5 s (the
      paper's "+-0.12 MPa" reading: the target trajectory tracked);
    - ``steady_band_mpa``: max |p_1 - p_set| from SETTLE_S after the reference arrives at
      each level to the level's end;
    - ``overshoot_pct``: the largest overshoot of a level, in % of its step;
    - ``min_speed_rad_s``, ``max_current_a``: what the drive was asked for."""
    from hydraulics_ctrl.closed_loop import run

    rng = np.random.default_rng(seed)
    n = int(round(len(levels) * hold_s / dt))
    reference = np.empty(n)

    def control(k: int, measured: dict[str, float]) -> tuple[float, dict[str, float]]:
        setpoint = levels[min(int(k * dt / hold_s), len(levels) - 1)]
        noisy = dict(measured)
        for key in ("cylinder_pressure_1", "cylinder_pressure_2"):
            noisy[key] += NOISE_PA * rng.standard_normal()
        u = controller.update(setpoint, noisy, dt)
        reference[k] = controller.reference.value
        return setpoint, {"motor_speed_setpoint": u, "enable": 1.0}

    start = float(plant.sensors()[plant.sensor_names.index("cylinder_pressure_1")])
    trace = run(plant, control, n, dt)
    p1, t = trace.true["cylinder_pressure_1"], trace.time
    follow = t > 0.5
    bands, overshoots = [], []
    previous = start
    for i, level in enumerate(levels):
        t0 = i * hold_s
        arrive = t0 + abs(level - previous) / controller.ramp_pa_s
        steady = (t >= arrive + SETTLE_S) & (t < t0 + hold_s)
        bands.append(float(np.max(np.abs(p1[steady] - level))))
        window = (t >= t0) & (t < t0 + hold_s)
        overshoots.append(max(0.0, float(np.max(np.sign(level - previous) * (p1[window] - level))))
                          / abs(level - previous) * 100.0)
        previous = level
    return {"accuracy_mpa": float(np.max(np.abs(p1[follow] - reference[follow]))) / 1e6,
            "steady_band_mpa": max(bands) / 1e6, "overshoot_pct": max(overshoots),
            "min_speed_rad_s": float(np.min(trace.true["motor_speed"])),
            "max_current_a": float(np.max(np.abs(trace.true["motor_current"]))),
            "trace": trace, "reference": reference}


class ServoPumpLaw:
    """The servo pump's law for :class:`hydraulics_ctrl.loop.ControlLoop` (the controller
    node): ``pid`` is :class:`PIDServoPump`, ``model`` the compound control
    (:class:`CompoundServoPump`, with the adaptive leakage estimate when
    ``leakage_adapt_per_s`` > 0), designed on the bench file's nominal values. Pressure
    mode only: the set point is the rodless chamber's pressure. While the plant side echoes
    that it is not applying commands (``applied_enable`` 0) the law holds at speed 0 and
    starts afresh when it does."""

    required = ("cylinder_pressure_1", "cylinder_pressure_2", "cylinder_position")

    def __init__(self, bench: dict, cfg: dict, table, kind: str, mode: str) -> None:
        from hydraulics_sim.plants.espcs.bench import ESPCSBench

        if mode != "pressure":
            raise ValueError(f"the servo pump has a pressure mode only, not {mode!r}")
        self.bench = ESPCSBench.from_mapping(bench, "bench_config")
        self.kind = kind
        self.limit = table.by_name("motor_speed_setpoint").maximum
        self.kp = float(cfg.get("speed_kp", PID_GAINS[0]))
        self.ki = float(cfg.get("speed_ki", PID_GAINS[1]))
        self.ramp = float(cfg.get("pressure_ramp_pa_s", RAMP_PA_S))
        self.adapt = float(cfg.get("leakage_adapt_per_s", 0.0))
        bad = [n for n, v in (("speed_kp", self.kp), ("speed_ki", self.ki), ("pressure_ramp_pa_s", self.ramp))
               if not (math.isfinite(v) and v > 0)]
        if bad or not (math.isfinite(self.adapt) and self.adapt >= 0):
            raise ValueError(f"servo pump law: {', '.join(bad) or 'leakage_adapt_per_s'} must be finite and positive")
        self.model = ServoPumpModel.from_bench(self.bench)   # once: its maps' tables take ms to build
        self.reset()

    def reset(self) -> None:
        """A fresh controller: its reference starts again from the measured pressure."""
        if self.kind == "pid":
            self.controller = PIDServoPump(self.kp, self.ki, max_speed=self.limit, ramp_pa_s=self.ramp)
        else:
            self.controller = CompoundServoPump(self.kp, self.ki, max_speed=self.limit, ramp_pa_s=self.ramp,
                                                model=self.model, adapt=self.adapt)

    def command(self, setpoint: dict[str, float], sensors: dict[str, float], dt: float) -> dict[str, float]:
        if sensors.get("applied_enable", 1.0) < 0.5:
            # the plant side is not applying commands (disarmed, or not yet armed: it echoes
            # enable 0): nothing to integrate. The law starts afresh once it applies them (a
            # controller that integrated while the rig was not yet armed overshot 8 MPa by up
            # to 1 MPa when the rig then took its command)
            self.reset()
            return {"motor_speed_setpoint": 0.0}
        u = self.controller.update(setpoint["pressure_setpoint"], sensors, dt)
        return {"motor_speed_setpoint": min(max(u, -self.limit), self.limit)}
