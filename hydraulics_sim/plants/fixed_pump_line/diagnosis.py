"""The fixed pump line as the gap diagnosis sees it (:class:`DiagnosisModel`): its
replay (:func:`.model.simulate_batch`), its sensors from its own signal table, its
three effects and the tolerances of its nominal values, its operating regimes."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from hydraulics_sim.diagnosis.model import BenchDiagnosis, median_state_std
from hydraulics_sim.diagnosis.where import SMOOTH_S, smooth
from hydraulics_sim.plants.fixed_pump_line import SIGNALS, model
from hydraulics_sim.plants.fixed_pump_line.bench import FixedPumpBench

INITIAL_SAMPLES_S = 0.01   # the initial pressure and speed: the median of the first 10 ms (against sensor noise)
STATE_OF = {"pump_pressure": 0, "drive_speed": 1}   # the states read from a recording, by signal


class FixedPumpLineDiagnosis(BenchDiagnosis):
    plant = "fixed_pump_line"
    signals = SIGNALS
    inputs = model.INPUTS
    assumed_commands = {"enable": (1.0, "taken as on throughout (1: the drive has no enable line)")}
    required_sensors = ("pump_pressure",)
    sensor_names = model.OUTPUTS
    alignment_signal = "drive_speed"   # the drive's lag: no hydraulic effect but the droop moves it
    pressure_signal = "pump_pressure"
    excitation = (("load_valve_opening", 1e-4), ("drive_speed_setpoint", 1e-3))
    parameter_index = model.P
    effects = model.EFFECTS
    # what a data sheet leaves open: the effective bulk modulus (hoses, air, temperature),
    # the throttle's discharge coefficient, the drive's speed loop
    recalibrated = {"bulk_modulus_pa": (0.85, 1.15), "discharge_coefficient": (0.9, 1.1),
                    "drive_time_constant_s": (0.5, 2.0)}
    out_width = len(model.OUTPUTS)

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str, effects: list[str] | None = None) -> FixedPumpLineDiagnosis:
        return cls(FixedPumpBench.from_mapping(raw, source, effects))

    def initial_state(self, measured: np.ndarray, signals: tuple[str, ...], dt: float) -> np.ndarray:
        """Pressure and speed: the median of their first samples, at least 0 (an empty line,
        a shaft at rest reading noise about 0: not a reverse speed)."""
        y0 = self.bench.initial_state()
        n = max(1, int(round(INITIAL_SAMPLES_S / dt)))
        for name, state in STATE_OF.items():
            if name in signals:
                y0[state] = max(float(np.median(measured[:n, signals.index(name)])), 0.0)
        return y0

    def initial_state_std(self, signals: tuple[str, ...], noise: np.ndarray, dt: float, n_states: int) -> np.ndarray:
        return median_state_std(STATE_OF, signals, noise, dt, n_states, INITIAL_SAMPLES_S)

    def simulate_into(self, y0: np.ndarray, inputs: np.ndarray, params: np.ndarray, dt: float,
                      out: np.ndarray) -> None:
        model.simulate_batch(y0, inputs, params, dt, out)

    def regimes(self, rig: dict[str, np.ndarray], inputs: np.ndarray, dt: float) -> dict[str, np.ndarray]:
        n = int(round(SMOOTH_S / dt))
        p_bar = smooth(rig["pump_pressure"], n) / 1e5
        crack_bar = self.physics["relief_crack_pa"] / 1e5
        out = {"line pressure": np.array(["< 50 bar", "50-150 bar", f"150 bar to {crack_bar:.0f} bar",
                                          "relief open"], dtype=object)[np.digitize(p_bar, [50, 150, crack_bar])]}
        dp = np.gradient(p_bar, dt)
        out["dynamics"] = np.where(np.abs(dp) > 50.0, "transient", "steady state").astype(object)
        opening = inputs[:, model.INPUTS.index("load_valve_opening")]
        out["load valve"] = np.array(["< 25 % open", "25-60 % open", ">= 60 % open"], dtype=object)[
            np.digitize(opening, [0.25, 0.6])]
        return out

    def map_axis(self, rig: dict[str, np.ndarray]) -> tuple[np.ndarray, str, np.ndarray] | None:
        if "drive_speed" not in rig:
            return None
        speed = rig["drive_speed"]
        return speed, "drive speed [rad/s]", np.linspace(min(float(speed.min()), 0.0), max(float(speed.max()), 1.0), 8)
