"""The ESPCS as the gap diagnosis sees it (:class:`DiagnosisModel`): its replay
(:func:`.model.simulate_batch` with the maps' tables), its sensors from its own signal
table, its effects and the tolerances of its nominal values, its operating regimes."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from hydraulics_sim.diagnosis.model import BenchDiagnosis
from hydraulics_sim.diagnosis.where import SMOOTH_S, smooth
from hydraulics_sim.plants.espcs import SIGNALS, model
from hydraulics_sim.plants.espcs.bench import ESPCSBench

INITIAL_SAMPLES_S = 0.01   # initial pressures, position, speed: the median of the first 10 ms
# the states read from a recording, by signal (the low side is read from port B: the
# solenoid valve 5.2 joins them)
STATE_OF = {"motor_speed": (0,), "pump_pressure_a": (7,), "cylinder_pressure_1": (8,), "cylinder_pressure_2": (9,),
            "pump_pressure_b": (10, 11), "cylinder_position": (12,)}
NON_NEGATIVE = {"cylinder_position"}


class ESPCSDiagnosis(BenchDiagnosis):
    plant = "espcs"
    signals = SIGNALS
    inputs = model.INPUTS
    assumed_commands = {"enable": (1.0, "taken as on throughout (the drive's enable was not recorded)")}
    required_sensors = ("cylinder_pressure_1",)
    sensor_names = model.OUTPUTS
    alignment_signal = "motor_speed"   # the drive's speed loop, the best-known dynamics
    pressure_signal = "cylinder_pressure_1"
    excitation = (("motor_speed_setpoint", 1e-2),)
    parameter_index = model.P
    effects = model.EFFECTS
    signed_effects = frozenset({"precharge_error"})
    # what a data sheet leaves open when the bench file gives no tolerances
    recalibrated = {"bulk_modulus_pa": (0.85, 1.15), "pump_leakage_coefficient_m3_s_pa": (0.75, 1.75),
                    "load_stiffness_n_m": (0.9, 1.1)}
    out_width = len(model.OUTPUTS) + len(model.EXTRA)
    # the sim node's and the rig's 1 kHz step (config/espcs/rig.dbc): an integrating plant
    # replayed at its stamps' period instead drifts (0.2 ms over 13 s: "unexplained 0.5 %")
    sample_period_s = 1e-3
    # its sim node and its rig echo both commands with every sample (config/espcs/signals.yaml)
    commands_from_echo = True

    def __init__(self, bench: ESPCSBench) -> None:
        super().__init__(bench)
        self.tables = model.Tables()

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str, effects: list[str] | None = None) -> ESPCSDiagnosis:
        return cls(ESPCSBench.from_mapping(raw, source, effects))

    def initial_state(self, measured: np.ndarray, signals: tuple[str, ...], dt: float) -> np.ndarray:
        """The bench file's state at rest, with each recorded state the median of its first
        samples. A recording that starts with the drive already carrying a current (mid-run:
        a bag whose recorder matched late) gets the drive in its steady state at that
        current: ``i_q`` as measured, the speed PI's integral holding it (no speed error)
        and the q-axis current PI's integral holding its ``R i_q`` (the drive's laws in
        :func:`.model.substep`); at rest all three are 0."""
        y0 = self.bench.initial_state()
        n = max(1, int(round(INITIAL_SAMPLES_S / dt)))
        for name, states in STATE_OF.items():
            if name in signals:
                value = float(np.median(measured[:n, signals.index(name)]))
                for state in states:
                    y0[state] = max(value, 0.0) if name in NON_NEGATIVE else value
        if "motor_current" in signals:
            p = self.physics
            i_q = float(np.median(measured[:n, signals.index("motor_current")]))
            k_t = 1.5 * p["pole_pairs"] * p["pm_flux_wb"]
            kp_s = p["inertia_kg_m2"] * p["speed_loop_bandwidth_rad_s"] / k_t
            ki_s = kp_s * p["speed_loop_bandwidth_rad_s"] / 4.0
            y0[3] = i_q
            y0[4] = i_q / ki_s
            y0[6] = i_q / p["current_loop_bandwidth_rad_s"]
        return y0

    def rest_samples(self, inputs: np.ndarray) -> int | None:
        """Rows up to the first step with the drive enabled and a speed asked: the pump at
        rest (a pressure median over the first 10 ms that took in the first ramp left the
        slow low side 260 Pa off for the whole replay of a noise-free sim recording)."""
        moving = (inputs[:, model.INPUTS.index("enable")] >= 0.5) & (
            inputs[:, model.INPUTS.index("motor_speed_setpoint")] != 0.0)
        return int(np.argmax(moving)) + 1 if moving.any() else None

    def initial_state_std(self, signals: tuple[str, ...], noise: np.ndarray, dt: float, n_states: int) -> np.ndarray:
        """1.2533 sigma / sqrt(n) for a median of n samples (its asymptotic efficiency)."""
        std = np.zeros(n_states)
        n = max(1, int(round(INITIAL_SAMPLES_S / dt)))
        for name, states in STATE_OF.items():
            if name in signals:
                for state in states:
                    std[state] = 1.2533 / np.sqrt(n) * noise[signals.index(name)]
        return std

    def simulate_into(self, y0: np.ndarray, inputs: np.ndarray, params: np.ndarray, dt: float,
                      out: np.ndarray) -> None:
        t = self.tables
        model.simulate_batch(y0, inputs, params, t.hold_p, t.hold_forward, t.hold_reverse, t.friction_v,
                             t.friction_f, dt, out)

    def regimes(self, rig: dict[str, np.ndarray], inputs: np.ndarray, dt: float) -> dict[str, np.ndarray]:
        n = int(round(SMOOTH_S / dt))
        out = {}
        if "cylinder_pressure_1" in rig:
            p_mpa = smooth(rig["cylinder_pressure_1"], n) / 1e6
            out["chamber 1 pressure"] = np.array(["< 3 MPa", "3-6 MPa", ">= 6 MPa"], dtype=object)[
                np.digitize(p_mpa, [3.0, 6.0])]
            dp = np.gradient(p_mpa, dt)
            out["dynamics"] = np.where(np.abs(dp) > 1.0, "transient", "steady state").astype(object)
        speed = inputs[:, model.INPUTS.index("motor_speed_setpoint")]
        out["motor"] = np.array(["reversing", "< 5 rad/s (dead zone)", ">= 5 rad/s"], dtype=object)[
            np.digitize(speed, [0.0, 5.0])]
        return out

    def map_axis(self, rig: dict[str, np.ndarray]) -> tuple[np.ndarray, str, np.ndarray] | None:
        if "motor_speed" not in rig:
            return None
        speed = rig["motor_speed"]
        return speed, "motor speed [rad/s]", np.linspace(float(speed.min()), max(float(speed.max()), 1.0), 8)
