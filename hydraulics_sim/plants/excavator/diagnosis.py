"""Seed 000's excavator as the gap diagnosis sees it (:class:`DiagnosisModel`): its replay
(:func:`.solver.simulate_batch`, the compiled solver in parallel over parameter sets), its
twelve sensors, its effects (:mod:`.effects`) and the tolerances of its nominal values.

The parameter vector is :func:`.solver.flat`'s: the pump's slots by their names
(:data:`layout.PARAMETERS`), then the sections', the front's and the shaft speed
(``shaft_speed``). The replay starts from the plant's rest (the pump at standby, the front
held at the bench file's angles) with the recorded pressures and, where the recording's
rods stand elsewhere, the joint angles that put them there.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.optimize import brentq

from hydraulics_sim.diagnosis.model import BenchDiagnosis, median_state_std
from hydraulics_sim.plants.excavator import SIGNALS, links, machine, pump, solver
from hydraulics_sim.plants.excavator import valve_block as vb
from hydraulics_sim.plants.excavator.bench import Excavator, from_mapping
from hydraulics_sim.plants.excavator.effects import EFFECTS
from hydraulics_sim.plants.excavator.plant import COMMANDS, SENSORS, ExcavatorPlant

INITIAL_SAMPLES_S = 0.01
STATE_OF = {"pump_pressure": pump.Y_PS, **{f"{s}_pressure_a": machine.PA0 + k for k, s in enumerate(vb.SECTIONS)},
            **{f"{s}_pressure_b": machine.PB0 + k for k, s in enumerate(vb.SECTIONS)}}
EFFECT_SLOTS = {k for cls in EFFECTS.values() for k in (*cls.parameters, *cls.shape_slots)}
# the nominal values a rig's may differ from (the model's own numerics are not physics)
NUMERICS = {"stick_velocity", "stop_stiffness", "stop_damping", "critical_flow_number", "flow_force_angle"}
INDEX = {name: i for name, i in pump.P.items()}
INDEX["shaft_speed"] = solver.N_FLAT - 1


class ExcavatorView:
    """The excavator with the bench interface :class:`BenchDiagnosis` reads."""

    def __init__(self, machine_: Excavator) -> None:
        self.machine = machine_
        self.physics = {n: float(machine_.p[i]) for n, i in pump.P.items() if n not in EFFECT_SLOTS | NUMERICS}
        self.physics["shaft_speed"] = float(machine_.shaft_speed)
        self.enabled = machine_.enabled
        self.effect_settings = dict(machine_.effect_settings or {})

    def effect_values(self, name: str) -> dict[str, float]:
        cls = EFFECTS[name]
        if name in self.enabled:
            return {k: self.effect_settings[name].get(k, v) for k, v in cls.parameters.items()}
        return dict(cls.parameters)

    def parameter_vector(self) -> np.ndarray:
        m = self.machine
        return solver.flat(m.p, m.c, m.g, m.shaft_speed)


class ExcavatorDiagnosis(BenchDiagnosis):
    plant = "excavator"
    signals = SIGNALS
    inputs = COMMANDS
    assumed_commands = {"enable": (1.0, "taken as on throughout (the enable was not recorded)")}
    required_sensors = ("pump_pressure",)
    sensor_names = SENSORS
    # No signal follows the commands unmoved by every effect: read against the nominal
    # replay, the offset of own-rig recordings whose true offset is 0 came out at +1.6 ms
    # from boom_rod_position (0.4 mm per bit on the DBC: at 30 mm/s a step every ~13 ms)
    # with a spool friction hidden, and at -3.5 ms from all signals (-8 to +6 ms from any
    # one) with a 20 ms LS line lag hidden. The rig echoes every command in its sensors'
    # cycle: with the echo recorded, the offset is 0.
    alignment_signal = None
    offset_from_echo = True
    pressure_signal = "pump_pressure"
    excitation = (("boom_valve", 1e-2), ("arm_valve", 1e-2), ("bucket_valve", 1e-2))
    parameter_index = INDEX
    effects = EFFECTS
    # what a data sheet leaves open when the bench file gives no tolerances
    recalibrated = {"bulk_modulus": (0.85, 1.15), "pump_volume": (0.8, 1.25), "drain_orifice_area": (0.7, 1.4),
                    "balance_offset_running": (0.9, 1.1)}
    out_width = len(SENSORS)
    sample_period_s = 1e-3
    commands_from_echo = True

    def __init__(self, machine_: Excavator) -> None:
        super().__init__(ExcavatorView(machine_))
        self.machine = machine_
        self.rest = ExcavatorPlant(machine_).rest

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str, effects: list[str] | None = None) -> ExcavatorDiagnosis:
        return cls(from_mapping(dict(raw), source, effects))

    def initial_state(self, measured: np.ndarray, signals: tuple[str, ...], dt: float) -> np.ndarray:
        """The plant's rest with each recorded pressure the median of its first 10 ms, and
        each joint turned to where its cylinder's recorded rod stands (a cylinder's length
        depends on its own joint only), where that is more than 1 mm from the rest's."""
        y0 = self.rest.copy()
        n = max(1, int(round(INITIAL_SAMPLES_S / dt)))
        for name, state in STATE_OF.items():
            if name in signals:
                y0[state] = float(np.median(measured[:n, signals.index(name)]))
        g = self.machine.g
        lengths, dl = np.empty(3), np.empty((3, 3))
        for k, section in enumerate(vb.SECTIONS):
            name = f"{section}_rod_position"
            if name not in signals:
                continue
            rod = float(np.median(measured[:n, signals.index(name)]))

            def off(angle, k=k, rod=rod):
                q = y0[machine.Q0:machine.Q0 + 3].copy()
                q[k] = angle
                links.cylinders(q, g, lengths, dl)
                return lengths[k] - g[links.CYL_MIN + k] - rod

            rest = y0[machine.Q0 + k]
            if abs(off(rest)) > 1e-3:
                try:
                    y0[machine.Q0 + k] = brentq(off, rest - 0.8, rest + 0.8, xtol=1e-9)
                except ValueError:
                    pass   # no angle within 0.8 rad of the rest puts the rod there: kept at rest
        return y0

    def initial_state_std(self, signals: tuple[str, ...], noise: np.ndarray, dt: float, n_states: int) -> np.ndarray:
        return median_state_std(STATE_OF, signals, noise, dt, n_states, INITIAL_SAMPLES_S)

    def simulate_into(self, y0: np.ndarray, inputs: np.ndarray, params: np.ndarray, dt: float,
                      out: np.ndarray) -> None:
        solver.simulate_batch(np.ascontiguousarray(y0), np.ascontiguousarray(inputs), np.ascontiguousarray(params),
                              dt, solver.DEFAULT_ATOL, solver.DEFAULT_RTOL, solver.FD_STEPS, out)
