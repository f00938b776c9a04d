"""The EP pump bench as a Python object: configuration -> parameter vector,
simulation (single, batched, and the ``solve_ivp`` reference), sensor effects.

    bench = Bench.from_config("ep_bench/bench.yaml", effects=["spool_friction"])
    result = bench.simulate(inputs, dt=1e-3)      # inputs: (T, 5) per layout.INPUTS
    result["displacement_ratio"]                  # (T,) array, SI units
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from hydraulics_hil.paths import ConfigError, load_yaml
from hydraulics_sim.plants.ep_bench import solver
from hydraulics_sim.plants.ep_bench.effects import EFFECTS
from hydraulics_sim.plants.ep_bench import model as ep_bench
from hydraulics_sim.plants.ep_bench.layout import EFFECT_PARAMETERS, INPUTS, N_INPUTS, N_PARAMS, N_STATES, P, PHYSICS, S
from hydraulics_sim.sensors import SensorModel

# shape parameters of effects: not switched, always at these values unless the config sets them
# (a bench file sets one under any effect's entry; the Stribeck exponents: 2 = the Gaussian
# curve of seed 002 (12b), model.spool_forces)
SHAPE_DEFAULTS = {"spool_friction_velocity": 1.0e-3, "spool_stribeck_exponent": 2.0,
                  "cylinder_stribeck_velocity": 0.01, "cylinder_stribeck_exponent": 2.0,
                  "air_polytropic_index": 1.4, "speed_ripple_order": 9.0,
                  "cylinder_bristle_stiffness": 0.0, "cylinder_bristle_damping": 0.0}
# shape parameters that may be 0: the cylinder friction's LuGre bristles (0: its static map)
ZERO_SHAPES = ("cylinder_bristle_stiffness", "cylinder_bristle_damping")
OUTPUTS = ep_bench.OUTPUTS
# every effect slot of the parameter vector is owned by a registered effect or is a shape
# parameter (else parameter_vector would leave it 0); checked once: registering adds owners
_UNOWNED = [name for name, _unit in EFFECT_PARAMETERS
            if name not in SHAPE_DEFAULTS and not any(name in c.parameters for c in EFFECTS.values())]
assert not _UNOWNED, f"effect parameters without an effect: {_UNOWNED}"


# physics parameters that must be > 0 (a volume, mass, area, modulus, ... of zero divides by
# zero in the model; a negative one runs and gives nonsense: a negative bulk modulus made
# the line pressure fall as the pump filled it) and those that may also be 0 (a friction,
# an inertia the model adds to a positive one, a spring, an orifice that may be shut)
POSITIVE_PHYSICS = (
    "bulk_modulus", "density", "orifice_transition_pressure", "n_pistons", "piston_pitch_radius", "piston_area",
    "swash_max_angle", "actuator_radius", "pushing_area", "pushing_dead_volume", "valve_discharge_coefficient",
    "spool_max_stroke", "spool_mass", "spool_viscous_damping", "feedback_radius", "magnet_force_gain",
    "coil_resistance", "coil_inductance", "drive_time_constant", "line_volume", "load_valve_discharge_coefficient",
    "relief_crack_pressure", "cylinder_area_a", "cylinder_area_b", "cylinder_stroke", "cylinder_dead_volume_a",
    "cylinder_dead_volume_b", "load_mass")
NON_NEGATIVE_PHYSICS = (
    "piston_mass", "swash_inertia", "barrel_inertia", "swash_viscous_friction", "pulling_area", "pushing_mass",
    "pulling_mass", "restoring_spring_rate", "restoring_spring_sharpness", "valve_area_gradient",
    "centering_spring_rate", "feedback_spring_rate", "load_valve_area", "relief_gradient", "directional_valve_area",
    "cylinder_viscous_friction")


def _check_physics(physics: Mapping[str, float], path: str) -> None:
    """Every physics parameter finite, the signs above, and ``swash_min_angle <
    swash_max_angle < pi/2`` (tan(phi) gives the displacement, seed 002 after (4b))."""
    bad = [f"{k} = {v}" for k, v in physics.items() if not math.isfinite(v)]
    bad += [f"{k} = {physics[k]:g} (must be > 0)" for k in POSITIVE_PHYSICS if k in physics and not physics[k] > 0]
    bad += [f"{k} = {physics[k]:g} (must be >= 0)" for k in NON_NEGATIVE_PHYSICS if k in physics and physics[k] < 0]
    lo, hi = physics["swash_min_angle"], physics["swash_max_angle"]   # (present: checked before)
    if not lo < hi < math.pi / 2:
        bad.append(f"swash angles {lo:g} .. {hi:g} rad (need min < max < pi/2)")
    if bad:
        raise ConfigError(f"{path}: physically impossible parameters: {'; '.join(bad)}")


@dataclass(frozen=True)
class Bench:
    """Nominal parameters, the effects switched on, and their magnitudes.

    A value: its mappings are read-only copies (``with_effects`` / ``with_model`` make
    changed benches), so its parameter vector is built once and kept."""

    physics: Mapping[str, float]
    effect_settings: Mapping[str, Mapping[str, float]]
    enabled: tuple[str, ...] = ()
    model: str = "detailed"
    shape: Mapping[str, float] = field(default_factory=lambda: dict(SHAPE_DEFAULTS))
    _p: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        freeze = object.__setattr__   # (frozen: the dataclass's own way to set fields here)
        freeze(self, "physics", MappingProxyType(dict(self.physics)))
        freeze(self, "effect_settings", MappingProxyType(
            {name: MappingProxyType(dict(values)) for name, values in self.effect_settings.items()}))
        freeze(self, "shape", MappingProxyType(dict(self.shape)))
        freeze(self, "enabled", tuple(self.enabled))

    def __reduce__(self):   # (pickle, copy: mappingproxy has no pickle of its own)
        return Bench, (dict(self.physics), {k: dict(v) for k, v in self.effect_settings.items()}, self.enabled,
                       self.model, dict(self.shape))

    @classmethod
    def from_config(cls, path: str = "ep_bench/bench.yaml", model: str | None = None,
                    effects: Iterable[str] | None = None) -> Bench:
        """Load a bench file (see config/ep_bench/bench.yaml). ``model`` and ``effects``
        override the file's ``model`` and ``enabled_effects``.

        Raises:
            ConfigError: unknown or missing parameters, unknown effects, bad model name.
        """
        return cls.from_mapping(load_yaml(path), str(path), model=model, effects=effects)

    @classmethod
    def from_mapping(cls, raw: Mapping, path: str = "<bench>", model: str | None = None,
                     effects: Iterable[str] | None = None) -> Bench:
        """As :meth:`from_config`, from an already loaded mapping (``path`` names it in errors)."""
        physics = {k: float(v) for k, v in (raw.get("parameters") or {}).items()}
        missing = [name for name, _ in PHYSICS if name not in physics and name != "model_reduced"]
        unknown = [k for k in physics if k not in P]
        if missing or unknown:
            raise ConfigError(f"{path}: missing parameters {missing}, unknown parameters {unknown}")
        _check_physics(physics, path)
        settings = {name: {k: float(v) for k, v in (values or {}).items()}
                    for name, values in (raw.get("effects") or {}).items()}
        for name, values in settings.items():
            bad = {k: v for k, v in values.items() if not math.isfinite(v)}
            if bad:
                raise ConfigError(f"{path}: effect {name!r}: {bad} not finite")
        shape = dict(SHAPE_DEFAULTS)   # a shape key under an effect's entry is in force (not ignored)
        for values in settings.values():
            shape.update({k: v for k, v in values.items() if k in SHAPE_DEFAULTS})
        bad = [f"{k} = {v:g}" for k, v in shape.items() if not (v >= 0 if k in ZERO_SHAPES else v > 0)]
        if bad:
            raise ConfigError(f"{path}: effect shape parameters must be > 0 (>= 0: {', '.join(ZERO_SHAPES)}): "
                              f"{', '.join(bad)}")
        bench = cls(physics=physics, effect_settings=settings, shape=shape,
                    model=model or str(raw.get("model", "detailed")))
        for name, values in settings.items():
            if name not in EFFECTS:
                raise ConfigError(f"{path}: unknown effect {name!r}; known: {', '.join(EFFECTS)}")
            for key in values:
                if key not in EFFECTS[name].parameters and key not in SHAPE_DEFAULTS:
                    raise ConfigError(f"{path}: effect {name!r} has no parameter {key!r}")
        return bench.with_effects(raw.get("enabled_effects") or () if effects is None else effects)

    def with_effects(self, effects: Iterable[str], **overrides: float) -> Bench:
        """A copy with exactly ``effects`` on (at their configured magnitudes, or
        ``overrides``), everything else neutral."""
        effects = tuple(effects)
        for name in effects:
            if name not in EFFECTS:
                raise ConfigError(f"unknown effect {name!r}; known: {', '.join(EFFECTS)}")
        if self.model not in ("detailed", "reduced"):
            raise ConfigError(f"model must be 'detailed' or 'reduced', not {self.model!r}")
        settings = {k: dict(v) for k, v in self.effect_settings.items()}
        for key, value in overrides.items():
            owner = [n for n in effects if key in EFFECTS[n].parameters]
            if not owner:
                raise ConfigError(f"{key!r} is not a parameter of the enabled effects {effects}")
            settings.setdefault(owner[0], {})[key] = float(value)
        return Bench(physics=dict(self.physics), effect_settings=settings, enabled=effects,
                     model=self.model, shape=dict(self.shape))

    def with_model(self, model: str) -> Bench:
        bench = Bench(self.physics, self.effect_settings, self.enabled, model, dict(self.shape))
        return bench.with_effects(self.enabled)

    def effect_values(self, name: str) -> dict[str, float]:
        """The parameters of effect ``name`` in force (neutral if it is off)."""
        parameters = EFFECTS[name].parameters
        values = dict(parameters)
        if name in self.enabled:
            for key, value in self.effect_settings.get(name, {}).items():
                if key in parameters:
                    values[key] = value
        return values

    def parameter_vector(self) -> np.ndarray:
        """The compiled model's ``p`` (layout.PARAMETERS order): a fresh copy (callers may
        change it) of the vector built on the first call (~25 us of Python; a copy ~1 us:
        a 2 s run of the reduced model costs ~1 ms in all)."""
        if self._p is None:
            object.__setattr__(self, "_p", self._build_parameter_vector())
        return self._p.copy()

    def _build_parameter_vector(self) -> np.ndarray:
        values = [0.0] * len(P)   # (filled as a list: item assignment into an array costs ~10 us more)
        for name, value in self.physics.items():
            values[P[name]] = value
        values[P["model_reduced"]] = 1.0 if self.model == "reduced" else 0.0
        for name, value in self.shape.items():
            values[P[name]] = value
        # every effect's slots neutral, then the enabled ones' values: an effect that shares a
        # slot with another (a "worn valve" of leak area and overlap) must not, switched off,
        # write its neutral value over the other's
        for cls in EFFECTS.values():
            if cls.kind == "model":
                for key, value in cls.parameters.items():
                    values[P[key]] = value
        for name in self.enabled:
            if EFFECTS[name].kind == "model":
                for key, value in self.effect_values(name).items():
                    values[P[key]] = value
        p = np.array(values, dtype=float)
        ep_bench.derive(p)
        return p

    def initial_state(self) -> np.ndarray:
        """The bench at rest: no pressure, no current, swash plate at its spring's neutral angle."""
        y = np.zeros(N_STATES)
        y[S["swash_angle"]] = min(max(self.physics["restoring_spring_neutral_angle"],
                                      self.physics["swash_min_angle"]), self.physics["swash_max_angle"])
        return y

    def simulate(self, inputs: np.ndarray, dt: float = 1e-3, y0: np.ndarray | None = None,
                 rtol: float = solver.DEFAULT_RTOL) -> SimResult:
        """Run ``inputs`` (T, 5) through the fixed-step solver, one row per ``dt`` [s]."""
        inputs = _check_inputs(inputs)
        _check_step(dt, rtol)
        y0 = self.initial_state() if y0 is None else _check_state(y0)
        states = np.empty((inputs.shape[0], N_STATES))
        out = np.empty((inputs.shape[0], ep_bench.OUT_WIDTH))
        substeps = solver.simulate(y0, inputs, self.parameter_vector(), dt, solver.atol_for(rtol),
                                   rtol, states, out)
        return SimResult(dt=dt, outputs=out[:, :ep_bench.N_OUTPUTS], states=states, substeps=int(substeps))


def simulate_batch(params: np.ndarray, inputs: np.ndarray, y0: np.ndarray, dt: float = 1e-3,
                   rtol: float = solver.DEFAULT_RTOL, out: np.ndarray | None = None) -> np.ndarray:
    """Outputs (B, T, n_outputs) of parameter sets ``params`` (B, n_params) on shared inputs.

    ``out``: a C-contiguous float (B, T, ep_bench.OUT_WIDTH) array to write into, for a
    caller that runs batch after batch (as the effect search does, candidates.window_sse):
    the result is a view of it (a fresh array of that size is paged in by the kernel
    at each call)."""
    inputs = _check_inputs(inputs)
    _check_step(dt, rtol)
    params = np.ascontiguousarray(params, dtype=float)
    if params.ndim != 2 or params.shape[1] != N_PARAMS:
        raise ValueError(f"params must be (B, {N_PARAMS}) parameter vectors (Bench.parameter_vector), "
                         f"got {params.shape}")
    bad = np.flatnonzero(~np.isfinite(params).all(axis=1))
    if bad.size:
        raise ValueError(f"parameter sets {bad[:5].tolist()} contain NaN or inf")
    y0 = np.asarray(y0, dtype=float)
    if y0.shape not in ((N_STATES,), (params.shape[0], N_STATES)) or not np.all(np.isfinite(y0)):
        raise ValueError(f"y0 must be finite, ({N_STATES},) or ({params.shape[0]}, {N_STATES}), got {y0.shape}")
    y0 = np.broadcast_to(y0, (params.shape[0], N_STATES)).copy()
    shape = (params.shape[0], inputs.shape[0], ep_bench.OUT_WIDTH)
    if out is None:
        out = np.empty(shape)
    elif not (isinstance(out, np.ndarray) and out.shape == shape and out.dtype == np.float64
              and out.flags.c_contiguous and out.flags.writeable):
        raise ValueError(f"out must be a writeable C-contiguous float64 array of shape {shape} "
                         "(B, T, ep_bench.OUT_WIDTH)")
    solver.simulate_batch(y0, inputs, params, dt, solver.atol_for(rtol), rtol, out)
    return out[:, :, :ep_bench.N_OUTPUTS]


def reference_simulate(bench: Bench, inputs: np.ndarray, dt: float = 1e-3, rtol: float = 1e-8,
                       y0: np.ndarray | None = None) -> SimResult:
    """The accuracy reference: ``scipy.integrate.solve_ivp`` (Radau) on the same
    right-hand side over each output step (inputs held, as in :meth:`Bench.simulate`),
    the limit stops a hybrid system (:class:`hydraulics_sim.reference.StopIntegrator`),
    enforced at the end of each step as the fixed-step solver does after its substeps
    (seed 002 Remark 1). The plate and spool of the reduced model are first-order stops
    (no velocity state: released by their rate). ``y0``: as in :meth:`Bench.simulate`."""
    from hydraulics_sim.reference import StopIntegrator

    inputs = _check_inputs(inputs)
    p = bench.parameter_vector()
    y = bench.initial_state() if y0 is None else _check_state(y0).copy()
    reduced = p[P["model_reduced"]] >= 0.5
    pairs = [(int(i_x), int(i_v), *ep_bench.stop_bounds(p, k)) for k, (i_x, i_v) in enumerate(ep_bench.STOP_PAIRS)]
    integrator = StopIntegrator(ep_bench.rhs, solver.jacobian, ep_bench.held_on_stop, p, pairs,
                                [reduced and k < 2 for k in range(len(pairs))], N_STATES, dt, rtol,
                                solver.atol_for(rtol))
    states = np.empty((inputs.shape[0], N_STATES))
    out = np.empty((inputs.shape[0], ep_bench.OUT_WIDTH))
    for k, u in enumerate(inputs):
        y = integrator.step(y, u, k * dt)
        ep_bench.project(y, p)
        states[k] = y
        ep_bench.outputs(y, u, p, out[k])
    return SimResult(dt=dt, outputs=out[:, :ep_bench.N_OUTPUTS], states=states, substeps=0)


@dataclass
class SimResult:
    """Outputs of a run: ``result["pump_pressure"]`` etc. (ep_bench.OUTPUTS), SI units."""

    dt: float
    outputs: np.ndarray
    states: np.ndarray
    substeps: int

    def __getitem__(self, name: str) -> np.ndarray:
        return self.outputs[:, OUTPUTS.index(name)]

    @property
    def time(self) -> np.ndarray:
        return (np.arange(self.outputs.shape[0]) + 1) * self.dt


def _check_inputs(inputs: np.ndarray) -> np.ndarray:
    inputs = np.ascontiguousarray(inputs, dtype=float)
    if inputs.ndim != 2 or inputs.shape[1] != N_INPUTS:
        raise ValueError(f"inputs must be (T, {N_INPUTS}) in the order {INPUTS}, got {inputs.shape}")
    if not np.all(np.isfinite(inputs)):
        raise ValueError("inputs contain NaN or inf")
    return inputs


def _check_state(y0) -> np.ndarray:
    y0 = np.asarray(y0, dtype=float)
    if y0.shape != (N_STATES,) or not np.all(np.isfinite(y0)):
        raise ValueError(f"y0 must be {N_STATES} finite values in the order of layout.STATES, got shape {y0.shape}, "
                         f"{int(np.sum(~np.isfinite(y0)))} of them NaN or inf")
    return y0


def _check_step(dt: float, rtol: float) -> None:
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive finite output step [s], got {dt!r}")
    if not (np.isfinite(rtol) and rtol > 0.0):
        raise ValueError(f"rtol must be positive and finite, got {rtol!r}")


def inputs_from(columns: Mapping[str, np.ndarray | float], length: int) -> np.ndarray:
    """Build an input array from named columns (missing ones: 0, enable: 1)."""
    u = np.zeros((length, N_INPUTS))
    u[:, INPUTS.index("enable")] = 1.0
    for name, values in columns.items():
        u[:, INPUTS.index(name)] = values
    return u


def sensor_model(settings: dict[str, dict[str, float]], dt: float, seed: int = 0) -> SensorModel:
    """The EP bench rig's sensor chain: the sensors of its signal table
    (``config/ep_bench/signals.yaml``) read from the model's outputs (``model.OUTPUTS``),
    with the sensor effects ``settings`` (effect name -> parameters; neutral: off)."""
    from hydraulics_hil.signals import load_signal_table
    from hydraulics_sim.plants.ep_bench import SIGNALS

    return SensorModel(settings, dt, seed, outputs=ep_bench.OUTPUTS, table=load_signal_table(SIGNALS))
