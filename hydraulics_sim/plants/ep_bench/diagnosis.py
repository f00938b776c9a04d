"""The EP bench as the gap diagnosis sees it (:class:`DiagnosisModel`): its replay
through the batched solver, its sensors, effects and tolerances, how its initial state
is read from a recording, and its operating regimes."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from hydraulics_sim.plants.ep_bench import solver
from hydraulics_sim.diagnosis.model import DiagnosisModel
from hydraulics_sim.diagnosis.where import SMOOTH_S, smooth
from hydraulics_sim.plants.ep_bench.effects import EFFECTS
from hydraulics_sim.plants.ep_bench import model as ep_model
from hydraulics_sim.plants.ep_bench.bench import Bench
from hydraulics_sim.plants.ep_bench.layout import INPUTS, N_STATES, P, S

SLOW_STATES = ("cylinder_position", "cylinder_pressure_a", "cylinder_pressure_b")
# pressures that can change within milliseconds: the median of their first 10 ms. One
# sample carries the transducer's noise (up to ~1 bar on the reference rig, clipped at
# its -1 bar end): a bench at rest then started the replay on the cavitation floor, and
# with entrained air the pressure build-up took 0.3 s longer than the rig's (the demo's
# first scored window then dominated the fit).
FAST_PRESSURES = ("pump_pressure", "control_pressure")
# states set from the first samples of the recording (the rig need not start at rest)
INITIAL_FROM_SIGNALS = ("swash_angle", "control_pressure", "coil_current", "spool_position", "pump_pressure",
                        "drive_speed", "cylinder_position", "cylinder_pressure_a", "cylinder_pressure_b")
# nominal parameters the recalibration baseline may move (the ones a bench file is least sure
# of), each within a tolerance band [x nominal] a real rig's value may take; a bench file's
# ``tolerances`` section (absolute bounds, SI) replaces these
RECALIBRATED = {"bulk_modulus": (0.85, 1.15), "load_valve_discharge_coefficient": (0.9, 1.1),
                "magnet_force_gain": (0.9, 1.1), "restoring_spring_pretension": (0.8, 1.2),
                "swash_viscous_friction": (0.2, 5.0), "cylinder_viscous_friction": (0.25, 4.0),
                "drive_time_constant": (0.02, 2.0)}


def initial_samples(name: str, dt: float) -> int:
    """Samples the initial value of state ``name`` is read from."""
    if name in SLOW_STATES:
        return max(1, int(round(0.1 / dt)))
    if name in FAST_PRESSURES:
        return max(1, int(round(0.01 / dt)))
    return 1


class EPBenchDiagnosis(DiagnosisModel):
    plant = "ep_bench"
    inputs = INPUTS
    # commands a rig may not have, the value the replay holds each at when it is not
    # recorded, and what that means: a pump-only rig has no directional valve and no
    # cylinder; a rig whose valve amplifier has no enable line is always enabled
    assumed_commands = {
        "directional_valve": (0.0, "held centred (0: the cylinder lines blocked), as on a pump-only rig"),
        "enable": (1.0, "taken as on throughout (1: the valve amplifier has no enable line)"),
    }
    required_sensors = ("pump_pressure", "swash_angle")   # without these the EP bench cannot be judged
    # the coil current's RL dynamics (seed 002 (11)) are the best-known part of the model
    # and no hydraulic effect moves them
    alignment_signal = "coil_current"
    pressure_signal = "pump_pressure"
    excitation = (("valve_voltage", 1e-3), ("load_valve_opening", 1e-4))
    parameter_index = P
    effects = {name: cls for name, cls in EFFECTS.items() if cls.kind == "model"}
    signed_effects = frozenset({"feedback_offset"})
    # the drive's speed ripple, 1 + a sin(k theta) on the shaft speed (model.shaft_speed)
    periodic = {"drive_speed_ripple": ("drive_speed", "speed_ripple_order")}
    recalibrated = RECALIBRATED
    out_width = ep_model.OUT_WIDTH

    def __init__(self, bench: Bench) -> None:
        from hydraulics_sim.plants.ep_bench.bench import sensor_model

        self.bench = bench
        self.physics = bench.physics
        self.enabled = tuple(bench.enabled)
        self.effect_settings = bench.effect_settings
        self._sensors = sensor_model({}, 1e-3)
        self.sensor_names = self._sensors.names

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str, effects: list[str] | None = None) -> EPBenchDiagnosis:
        return cls(Bench.from_mapping(raw, source, effects=effects))

    def effect_values(self, name: str) -> dict[str, float]:
        return self.bench.effect_values(name)

    def parameter_vector(self) -> np.ndarray:
        return self.bench.parameter_vector()

    def output_columns(self) -> np.ndarray:
        return self._sensors.columns

    def sensor_ranges(self) -> np.ndarray:
        return self._sensors.ranges

    def initial_state(self, measured: np.ndarray, signals: tuple[str, ...], dt: float) -> np.ndarray:
        physics = self.physics
        y0 = self.bench.initial_state()
        for name in INITIAL_FROM_SIGNALS:
            if name in signals:
                # trapped cylinder chambers and the rod change slowly: average their first 100 ms
                # against sensor noise; the fast pressures: median of 10 ms; the rest: the first sample
                column = measured[:, signals.index(name)]
                n = initial_samples(name, dt)
                if name in SLOW_STATES:
                    y0[S[name]] = column[:n].mean()
                elif name in FAST_PRESSURES:
                    y0[S[name]] = float(np.median(column[:n]))
                else:
                    y0[S[name]] = column[0]
        y0[S["swash_angle"]] = np.clip(y0[S["swash_angle"]], physics["swash_min_angle"], physics["swash_max_angle"])
        stroke = physics["cylinder_stroke"]
        y0[S["cylinder_position"]] = np.clip(y0[S["cylinder_position"]], 0.0, stroke)
        for stop in (0.0, stroke):   # a rod within 1 mm of an end stop rests on it (sensor noise is ~mm)
            if abs(y0[S["cylinder_position"]] - stop) < 1e-3:
                y0[S["cylinder_position"]] = stop
        y0[S["spool_position"]] = np.clip(y0[S["spool_position"]], -physics["spool_max_stroke"],
                                          physics["spool_max_stroke"])
        return y0

    def initial_state_std(self, signals: tuple[str, ...], noise: np.ndarray, dt: float, n_states: int) -> np.ndarray:
        """sigma / sqrt(n) for a mean of n samples, 1.2533 sigma / sqrt(n) for a median (its
        asymptotic efficiency for normal noise), sigma for one sample."""
        std = np.zeros(n_states)
        for j, name in enumerate(signals):
            if name not in INITIAL_FROM_SIGNALS:
                continue
            n = initial_samples(name, dt)
            factor = 1.0 if n == 1 else (1.0 if name in SLOW_STATES else 1.2533) / np.sqrt(n)
            std[S[name]] = factor * noise[j]
        return std

    def simulate_into(self, y0: np.ndarray, inputs: np.ndarray, params: np.ndarray, dt: float,
                      out: np.ndarray) -> None:
        solver.simulate_batch(y0, inputs, params, dt, solver.atol_for(solver.DEFAULT_RTOL), solver.DEFAULT_RTOL, out)

    def regimes(self, rig: dict[str, np.ndarray], inputs: np.ndarray, dt: float) -> dict[str, np.ndarray]:
        return regimes(rig, inputs, dt, self.physics["swash_max_angle"], self.physics["swash_min_angle"])

    def map_axis(self, rig: dict[str, np.ndarray]) -> tuple[np.ndarray, str, np.ndarray] | None:
        """The displacement ratio tan(phi)/tan(phi_max) (seed 002 (2))."""
        if "swash_angle" not in rig:
            return None
        alpha = np.tan(np.clip(rig["swash_angle"], 0, None)) / np.tan(self.physics["swash_max_angle"])
        return alpha, "displacement ratio [1]", np.linspace(0, 1.05, 8)


def regimes(rig: dict[str, np.ndarray], inputs: np.ndarray, dt: float, swash_max: float,
            swash_min: float) -> dict[str, np.ndarray]:
    """Operating-regime label arrays (strings) per variable, from the recorded signals."""
    n = int(round(SMOOTH_S / dt))
    out: dict[str, np.ndarray] = {}
    p_bar = smooth(rig["pump_pressure"], n) / 1e5
    out["pump pressure"] = np.array(["< 50 bar", "50-100 bar", "100-200 bar", ">= 200 bar"], dtype=object)[
        np.digitize(p_bar, [50, 100, 200])]
    phi = smooth(rig["swash_angle"], n)
    ratio = np.tan(np.clip(phi, 0, None)) / np.tan(swash_max)
    out["displacement"] = np.array(["< 25 %", "25-50 %", "50-75 %", ">= 75 %"], dtype=object)[
        np.digitize(ratio, [0.25, 0.5, 0.75])]
    rate = np.gradient(phi, dt)
    out["swash plate motion"] = np.where(rate > 0.2, "stroking", np.where(rate < -0.2, "destroking", "steady")).astype(object)
    span = swash_max - swash_min
    out["limit stops"] = np.where(phi > swash_max - 0.02 * span, "at max stop",
                                  np.where(phi < swash_min + 0.02 * span, "at min stop", "between stops")).astype(object)
    dp = np.gradient(p_bar, dt)
    out["dynamics"] = np.where((np.abs(dp) > 50.0) | (np.abs(rate) > 0.2), "transient", "steady state").astype(object)
    if "drive_speed" in rig:
        rpm = smooth(rig["drive_speed"], n) * 30 / np.pi
        out["drive speed"] = np.array(["< 1300 rpm", "1300-1600 rpm", ">= 1600 rpm"], dtype=object)[
            np.digitize(rpm, [1300, 1600])]
    if "cylinder_position" in rig:
        v = np.gradient(smooth(rig["cylinder_position"], 5 * n), dt)
        out["cylinder motion"] = np.where(v > 0.005, "extending", np.where(v < -0.005, "retracting", "still")).astype(object)
    out["directional valve"] = np.where(inputs[:, INPUTS.index("directional_valve")] > 0.05, "open to extend",
                                        np.where(inputs[:, INPUTS.index("directional_valve")] < -0.05,
                                                 "open to retract", "closed")).astype(object)
    return out


assert N_STATES == len(S)
