"""Seed 002's drive train as the gap diagnosis sees it (:class:`DiagnosisModel`): its
replay (the compiled solver in parallel over parameter sets), its nine sensors, and the
EP unit's effects once per unit, so that the ranking says which unit shows one
("secondary.swash_friction": the secondary unit's swash-plate friction).

Names: a unit's effect is ``<unit>.<effect>`` and its parameters ``<unit>.<parameter>``
(``primary`` or ``secondary``, the EP bench's names after the dot); the train's own
parameters are ``train.<name>``. Entrained air is the oil's: it acts on the coupling
volume and the primary's control chamber through the primary's parameters, so it is a
candidate once, ``primary.entrained_air``.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from hydraulics_sim.diagnosis.model import BenchDiagnosis, median_state_std
from hydraulics_sim.effect import Effect
from hydraulics_sim.plants.drive_train import SIGNALS, model, solver
from hydraulics_sim.plants.drive_train.layout import INPUTS, TRAIN, TRAIN_AT, T, U, UNIT_1, UNIT_2
from hydraulics_sim.plants.drive_train.plant import COMMANDS, SENSORS, DriveTrainPlant
from hydraulics_sim.plants.drive_train.train import DriveTrain
from hydraulics_sim.plants.ep_bench.effects import EFFECTS
from hydraulics_sim.plants.ep_bench.layout import P, PHYSICS

UNITS = {"primary": UNIT_1, "secondary": UNIT_2}
UNIT_EFFECTS = ("spool_friction", "swash_friction", "valve_deadband", "volumetric_loss", "torque_loss",
                "flow_forces", "feedback_offset")
FLUID_EFFECTS = ("entrained_air",)   # the primary's parameters carry the oil's
INITIAL_SAMPLES_S = 0.01
STATE_OF = {"high_pressure": model.Y_P_H, "primary_shaft_speed": model.Y_OMEGA_1,
            "secondary_shaft_speed": model.Y_OMEGA_2, "swash_angle_1": 0, "swash_angle_2": 6,
            "control_pressure_1": model.Y_P_A1, "control_pressure_2": model.Y_P_A2, "coil_current_1": 3,
            "coil_current_2": 9}


def _scoped(unit: str, d: Mapping[str, float]) -> dict[str, float]:
    return {f"{unit}.{k}": v for k, v in d.items()}


def _unscoped(unit: str, d: Mapping[str, float]) -> dict[str, float]:
    n = len(unit) + 1
    return {k[n:]: v for k, v in d.items() if k.startswith(unit + ".")}


def unit_effect(cls: type[Effect], unit: str) -> type[Effect]:
    """The EP effect ``cls`` on one unit: its parameters and shape slots scoped to it."""
    class UnitEffect(cls):
        name = f"{unit}.{cls.name}"
        enters = f"the {unit} unit's " + cls.enters
        parameters = _scoped(unit, cls.parameters)
        shape_slots = tuple(f"{unit}.{k}" for k in cls.shape_slots)

        @classmethod
        def shape_of(c, reference, slots):
            return cls.shape_of(_unscoped(unit, reference), _unscoped(unit, slots))

        @classmethod
        def shaped(c, reference, shape, slots):
            values, fixed = cls.shaped(_unscoped(unit, reference), shape, _unscoped(unit, slots))
            return _scoped(unit, values), _scoped(unit, fixed)

    UnitEffect.__name__ = UnitEffect.__qualname__ = f"{unit.capitalize()}{cls.__name__}"
    return UnitEffect


REGISTRY = {f"{u}.{e}": unit_effect(EFFECTS[e], u) for u in UNITS for e in UNIT_EFFECTS}
REGISTRY.update({f"primary.{e}": unit_effect(EFFECTS[e], "primary") for e in FLUID_EFFECTS})
INDEX = {f"{u}.{name}": base + i for u, base in UNITS.items() for name, i in P.items()}
INDEX.update({f"train.{name}": TRAIN_AT + T[name] for name, _unit in TRAIN})


class TrainView:
    """The drive train with the bench interface :class:`BenchDiagnosis` reads: scoped
    physics, effects on, their settings, ``effect_values`` and ``parameter_vector``."""

    def __init__(self, train: DriveTrain) -> None:
        self.train = train
        physics_names = [n for n, _unit in PHYSICS if n != "model_reduced"]
        self.physics = {**{f"{u}.{n}": float(b.physics[n]) for u, b in self._units() for n in physics_names},
                        **{f"train.{n}": float(v) for n, v in train.train.items()}}
        self.enabled = tuple(f"{u}.{e}" for u, b in self._units() for e in b.enabled if f"{u}.{e}" in REGISTRY)
        self.effect_settings = {f"{u}.{e}": _scoped(u, values) for u, b in self._units()
                                for e, values in b.effect_settings.items() if f"{u}.{e}" in REGISTRY}

    def _units(self):
        return (("primary", self.train.primary), ("secondary", self.train.secondary))

    def effect_values(self, name: str) -> dict[str, float]:
        unit, effect = name.split(".", 1)
        bench = self.train.primary if unit == "primary" else self.train.secondary
        return _scoped(unit, bench.effect_values(effect))

    def parameter_vector(self) -> np.ndarray:
        return self.train.parameter_vector()


class DriveTrainDiagnosis(BenchDiagnosis):
    plant = "drive_train"
    signals = SIGNALS
    inputs = COMMANDS
    assumed_commands = {"enable": (1.0, "taken as on throughout (the enable was not recorded)")}
    required_sensors = ("high_pressure",)
    sensor_names = SENSORS
    alignment_signal = "coil_current_1"   # the coil (11): R and L, moved by no effect
    pressure_signal = "high_pressure"
    excitation = (("valve_voltage_1", 1e-2), ("valve_voltage_2", 1e-2))
    parameter_index = INDEX
    effects = REGISTRY
    signed_effects = frozenset({"primary.feedback_offset", "secondary.feedback_offset"})
    recalibrated = {"primary.bulk_modulus": (0.85, 1.15), "train.coupling_volume": (0.8, 1.25),
                    "train.vehicle_mass": (0.9, 1.2), "train.rolling_resistance": (0.7, 1.5),
                    "train.engine_time_constant": (0.5, 2.0)}
    out_width = model.N_OUTPUTS
    sample_period_s = 1e-3
    commands_from_echo = True

    def __init__(self, train: DriveTrain) -> None:
        super().__init__(TrainView(train))
        self.train = train
        self.rest = DriveTrainPlant(train).rest
        self._columns = np.array([model.OUTPUTS.index(n) for n in SENSORS])

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str, effects: list[str] | None = None) -> DriveTrainDiagnosis:
        """``effects``: scoped names (``secondary.swash_friction``), each unit's on its own."""
        raw = dict(raw)
        if effects is not None:
            bad = [e for e in effects if e.split(".", 1)[0] not in UNITS or e.split(".", 1)[-1] not in EFFECTS]
            if bad:
                raise ValueError(f"{source}: effects {bad}: name them per unit, e.g. secondary.swash_friction")
            for unit in UNITS:
                raw[unit] = {**raw[unit], "enabled_effects": [e.split(".", 1)[1] for e in effects
                                                              if e.startswith(unit + ".")]}
            raw.pop("enabled_effects", None)
        return cls(DriveTrain.from_mapping(raw, source))

    def output_columns(self) -> np.ndarray:
        return self._columns

    def initial_state(self, measured: np.ndarray, signals: tuple[str, ...], dt: float) -> np.ndarray:
        """The rest the plant settles in under the safe command, each recorded state the
        median of its first 10 ms (the angles within their stops)."""
        y0 = self.rest.copy()
        n = max(1, int(round(INITIAL_SAMPLES_S / dt)))
        for name, state in STATE_OF.items():
            if name in signals:
                y0[state] = float(np.median(measured[:n, signals.index(name)]))
        for k in range(model.STOP_PAIRS.shape[0]):
            lo, hi = model.stop_bounds(self.train.parameter_vector(), k)
            y0[model.STOP_PAIRS[k, 0]] = min(max(y0[model.STOP_PAIRS[k, 0]], lo), hi)
        return y0

    def initial_state_std(self, signals: tuple[str, ...], noise: np.ndarray, dt: float, n_states: int) -> np.ndarray:
        return median_state_std(STATE_OF, signals, noise, dt, n_states, INITIAL_SAMPLES_S)

    def simulate_into(self, y0: np.ndarray, inputs: np.ndarray, params: np.ndarray, dt: float,
                      out: np.ndarray) -> None:
        u = np.zeros((inputs.shape[0], len(INPUTS)))
        for j, name in enumerate(COMMANDS):
            u[:, U[name]] = inputs[:, j]
        solver.simulate_batch(y0, u, params, dt, solver.DEFAULT_ATOL, solver.DEFAULT_RTOL, out)
