"""A drive-train file (``config/drive_train/train.yaml``) -> the compiled model's parameter
vector, and runs of it: :func:`simulate` (the compiled Rosenbrock-W solver,
:mod:`hydraulics_sim.plants.drive_train.solver`) and its accuracy reference
:func:`reference_simulate` (Radau over each output step with the limit stops as events,
:class:`hydraulics_sim.reference.StopIntegrator`)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydraulics_hil.paths import ConfigError, load_yaml
from hydraulics_sim.plants.drive_train import model, solver
from hydraulics_sim.plants.drive_train.layout import (INPUTS, N_INPUTS, N_PARAMS, N_STATES, PRIMARY, SECONDARY, S,
                                                      TRAIN, TRAIN_AT, UNIT_1, UNIT_2)
from hydraulics_sim.plants.ep_bench import model as unit
from hydraulics_sim.plants.ep_bench.bench import Bench

POSITIVE = ("coupling_volume", "gear_ratio", "engine_time_constant", "engine_inertia", "relief_crack_pressure",
            "wheel_radius", "axle_ratio", "engine_max_speed", "engine_governor_band")
NON_NEGATIVE = ("low_pressure", "relief_gradient", "vehicle_mass", "rolling_resistance", "drag_area", "air_density")


@dataclass(frozen=True)
class DriveTrain:
    """The two units (EP benches: only their unit parameters are used) and the train's own
    parameters; ``model``: ``detailed`` or ``reduced`` for both units."""

    primary: Bench
    secondary: Bench
    train: dict
    model: str = "detailed"

    initial: dict | None = None

    @classmethod
    def from_config(cls, path: str | Path = "drive_train/train.yaml", model: str | None = None) -> DriveTrain:
        return cls.from_mapping(load_yaml(path), str(path), model)

    @classmethod
    def from_mapping(cls, raw, path: str = "<drive train>", model: str | None = None) -> DriveTrain:
        """As :meth:`from_config`, from a loaded mapping. A unit's ``enabled_effects``
        replaces its bench file's; a top-level ``enabled_effects`` (a replay's or a rig's
        ``--effects``) replaces both units' lists: names with a unit
        (``secondary.spool_friction``) each that unit's, names without one both units'."""
        if not isinstance(raw, dict):
            raise ConfigError(f"{path}: not a mapping")
        model = model or str(raw.get("model", "detailed"))
        if model not in ("detailed", "reduced"):
            raise ConfigError(f"{path}: model must be detailed or reduced, not {model!r}")
        units = []
        top = list(raw["enabled_effects"]) if raw.get("enabled_effects") is not None else None
        scoped = top is not None and all("." in e for e in top)
        for side in ("primary", "secondary"):
            entry = raw.get(side)
            if not isinstance(entry, dict) or "bench" not in entry:
                raise ConfigError(f"{path}: {side} needs a bench file (bench: ...)")
            bench = load_yaml(entry["bench"])
            bench["parameters"] = {**bench.get("parameters", {}), **(entry.get("parameters") or {})}
            # a top-level effects section names each effect and parameter with its unit
            # ("secondary.spool_friction": {"secondary.spool_static_friction": 12.0}; a rig
            # case of the blinded benchmark): merged into that unit's
            for name, values in (raw.get("effects") or {}).items():
                unit, _, effect = str(name).partition(".")
                if unit == side:
                    bench["effects"] = {**bench.get("effects", {}), effect: {
                        k.partition(".")[2]: v for k, v in (values or {}).items()}}
            if entry.get("enabled_effects") is not None:   # this unit's own (a rig's hidden effect)
                bench["enabled_effects"] = list(entry["enabled_effects"])
            if top is not None:   # both units' (unscoped names) or each its own (scoped)
                bench["enabled_effects"] = ([e.partition(".")[2] for e in top if e.partition(".")[0] == side]
                                            if scoped else top)
            units.append(Bench.from_mapping(bench, f"{path}: {side}", model=model))
        train = {k: float(v) for k, v in (raw.get("train") or {}).items()}
        names = [n for n, _unit in TRAIN]
        missing, unknown = [n for n in names if n not in train], [k for k in train if k not in names]
        bad = [f"{k} = {v:g}" for k, v in train.items() if not math.isfinite(v)]
        bad += [f"{k} = {train[k]:g} (must be > 0)" for k in POSITIVE if k in train and not train[k] > 0]
        bad += [f"{k} = {train[k]:g} (must be >= 0)" for k in NON_NEGATIVE if k in train and not train[k] >= 0]
        if missing or unknown or bad:
            raise ConfigError(f"{path}: train: missing {missing}, unknown {unknown}, impossible {bad}")
        initial = {k: float(v) for k, v in (raw.get("initial") or {}).items()}
        wrong = [k for k, v in initial.items()
                 if k not in ("primary_shaft_speed", "secondary_shaft_speed") or not (math.isfinite(v) and v >= 0)]
        if wrong:
            raise ConfigError(f"{path}: initial: {wrong}: only primary_shaft_speed and secondary_shaft_speed, "
                              f"finite and >= 0 [rad/s]")
        return cls(units[0], units[1], train, model, initial)

    def parameter_vector(self) -> np.ndarray:
        p = np.empty(N_PARAMS)
        p[UNIT_1:UNIT_2] = self.primary.parameter_vector()
        p[UNIT_2:TRAIN_AT] = self.secondary.parameter_vector()
        p[TRAIN_AT:] = [self.train[name] for name, _unit in TRAIN]
        return p

    def initial_state(self, primary_speed: float | None = None, secondary_speed: float | None = None) -> np.ndarray:
        """At rest: no current, each plate at its spring's neutral angle, the high side at
        the low side's pressure, the engine at ``primary_speed`` [rad/s] without torque, the
        vehicle's secondary shaft at ``secondary_speed`` [rad/s] (default: the file's
        ``initial``, else 0)."""
        given = self.initial or {}
        primary_speed = given.get("primary_shaft_speed", 0.0) if primary_speed is None else primary_speed
        secondary_speed = given.get("secondary_shaft_speed", 0.0) if secondary_speed is None else secondary_speed
        y = np.zeros(N_STATES)
        for offset, bench in ((PRIMARY, self.primary), (SECONDARY, self.secondary)):
            physics = bench.physics
            y[offset + unit.Y_SWASH_ANGLE] = min(max(physics["restoring_spring_neutral_angle"],
                                                     physics["swash_min_angle"]), physics["swash_max_angle"])
        y[S["high_pressure"]] = self.train["low_pressure"]
        y[S["primary_shaft_speed"]] = primary_speed
        y[S["secondary_shaft_speed"]] = secondary_speed
        return y

    def with_vehicle(self, on: bool) -> DriveTrain:
        """The same train with its vehicle (the file's mass) or with the secondary's speed
        an input (mass 0)."""
        mass = self.train["vehicle_mass"] if on else 0.0
        return DriveTrain(self.primary, self.secondary, {**self.train, "vehicle_mass": mass}, self.model, self.initial)


@dataclass
class TrainResult:
    """Outputs of a run: ``result["high_pressure"]`` etc. (model.OUTPUTS), SI units."""

    dt: float
    outputs: np.ndarray
    states: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        return self.outputs[:, model.OUTPUTS.index(name)]

    @property
    def time(self) -> np.ndarray:
        return (np.arange(self.outputs.shape[0]) + 1) * self.dt


RTOL = 1.0e-6
ATOL = 1.0e-6 * model.STATE_SCALE


def _checked(train: DriveTrain, inputs: np.ndarray, y0: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    inputs = np.ascontiguousarray(inputs, dtype=float)
    if inputs.ndim != 2 or inputs.shape[1] != N_INPUTS:
        raise ValueError(f"inputs must be (T, {N_INPUTS}): {', '.join(INPUTS)}")
    if not np.all(np.isfinite(inputs)):
        raise ValueError("inputs must be finite")
    if np.any(inputs[:, INPUTS.index("secondary_shaft_speed")] < 0):
        raise ValueError("secondary_shaft_speed must be >= 0 (the torque loss (6) holds for forward motion)")
    y = train.initial_state() if y0 is None else np.array(y0, dtype=float)
    if y.shape != (N_STATES,) or not np.all(np.isfinite(y)):
        raise ValueError(f"y0 must be {N_STATES} finite values (layout.STATES)")
    return inputs, y.copy()


def simulate(train: DriveTrain, inputs: np.ndarray, dt: float = 1e-3, y0: np.ndarray | None = None,
             rtol: float = solver.DEFAULT_RTOL) -> TrainResult:
    """Run ``inputs`` (T, layout.INPUTS), one row per output step of ``dt`` [s], held over
    the step, through the compiled Rosenbrock-W solver (:mod:`.solver`)."""
    inputs, y = _checked(train, inputs, y0)
    states = np.empty((inputs.shape[0], N_STATES))
    out = np.empty((inputs.shape[0], model.N_OUTPUTS))
    solver.simulate(y, inputs, train.parameter_vector(), dt, rtol / solver.DEFAULT_RTOL * solver.DEFAULT_ATOL,
                    rtol, states, out)
    return TrainResult(dt, out, states)


def reference_simulate(train: DriveTrain, inputs: np.ndarray, dt: float = 1e-3, y0: np.ndarray | None = None,
                       rtol: float = RTOL) -> TrainResult:
    """The accuracy reference of :func:`simulate`: Radau on :func:`model.rhs` over each
    output step, the plates' and spools' stops a hybrid system (seed 002 Remark 1; the
    reduced model's plate and spool are first-order stops)."""
    from hydraulics_sim.reference import StopIntegrator

    inputs, y = _checked(train, inputs, y0)
    p = train.parameter_vector()
    reduced = train.model == "reduced"
    pairs = [(int(i_x), int(i_v), *model.stop_bounds(p, k)) for k, (i_x, i_v) in enumerate(model.STOP_PAIRS)]
    integrator = StopIntegrator(model.rhs, model.jacobian, model.held_on_stop, p, pairs, [reduced] * len(pairs),
                                N_STATES, dt, rtol, rtol / RTOL * ATOL)
    states = np.empty((inputs.shape[0], N_STATES))
    out = np.empty((inputs.shape[0], model.N_OUTPUTS))
    scratch = np.empty(N_STATES)
    for k, u in enumerate(inputs):
        y = integrator.step(y, u, k * dt)
        model.project(y, p)
        states[k] = y
        model.outputs(y, u, p, out[k], scratch)
    return TrainResult(dt, out, states)
