"""An excavator bench file (``config/excavator/bench.yaml``) -> the model's parameter arrays.

Keys (SI units; every one optional but ``plant``):

- ``plant: excavator``;
- ``shaft_speed``: the diesel's speed at the pump [rad/s] (the paper's 1000 rpm);
- ``pump_design``: fields of :class:`pump.PumpDesign` (the PC's set pressure, the margin,
  spool diameters ...), from which :func:`pump.parameters` derives the spring preloads;
- ``pump``: any slot of :data:`layout.PARAMETERS` by name, set after the design;
- ``front``: fields of :class:`links.Front` (lengths, masses, attachment points, the
  ground and the soil);
- ``sections``: per section (``boom``, ``arm``, ``bucket``) any row of
  :data:`valve_block.CYLINDER` by name (areas, dead volumes, friction, leakage, valve area,
  compensator drop);
- ``initial``: the joint angles [rad] the machine starts held at (``boom``, ``arm``,
  ``bucket``; :func:`machine.hold_state`);
- ``effects``: each unmodelled effect's parameters at scale 1 (:mod:`.effects`);
  ``enabled_effects``: the ones the sim has on (every other one is off exactly, its
  parameters at their neutral values, whatever ``pump`` or the model's defaults say);
- ``sensor_effects``, ``sensor_seed``: as for every plant (:mod:`hydraulics_sim.sensors`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from hydraulics_sim.effect import parse_effects
from hydraulics_sim.plants.excavator import links, machine, pump
from hydraulics_sim.plants.excavator import valve_block as vb
from hydraulics_sim.plants.excavator.effects import EFFECTS

KEYS = {"plant", "description", "shaft_speed", "pump_design", "pump", "front", "sections", "initial",
        "effects", "enabled_effects", "sensor_effects", "sensor_seed", "dt"}
EFFECT_SLOTS = {k for cls in EFFECTS.values() for k in cls.parameters}
POSITIVE = ("bulk_modulus", "density", "kinematic_viscosity", "pump_volume", "fc_line_volume", "control_dead_volume",
            "control_piston_mass", "fc_mass", "pc_mass", "control_piston_stroke", "max_displacement",
            "stick_velocity", "fc_stribeck_velocity", "pc_stribeck_velocity")


@dataclass
class Excavator:
    """The arrays :func:`machine.rhs` takes, and where the machine starts."""

    p: np.ndarray          # the pump's parameters (layout.PARAMETERS)
    c: np.ndarray          # (3, N_CYL): the sections' (valve_block.CYLINDER)
    g: np.ndarray          # the front's geometry (links.N_GEOMETRY)
    shaft_speed: float     # rad/s
    angles: tuple[float, float, float]   # rad: boom, arm, bucket at the start
    enabled: tuple[str, ...] = ()        # the effects on
    effect_settings: dict | None = None  # effect -> its parameters at scale 1 (the bench file's)

    def hold_state(self) -> np.ndarray:
        return machine.hold_state(self.p, self.c, self.g, angles=self.angles)


def _mapping(config: dict, key: str, source: str) -> dict:
    value = config.get(key) or {}
    if not isinstance(value, dict):
        raise ValueError(f"{source}: {key} must be a mapping, not {type(value).__name__}")
    return value


def _number(value, where: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {value!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{where}: {value!r} is not finite")
    return x


def _fields(cls, values: dict, where: str) -> dict:
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; known: {sorted(known)}")
    out = {}
    for name, value in values.items():
        if isinstance(value, (list, tuple)):
            out[name] = tuple(_number(v, f"{where}.{name}") for v in value)
            if len(out[name]) != len(getattr(cls(), name)):
                raise ValueError(f"{where}.{name}: {len(out[name])} values, {len(getattr(cls(), name))} wanted")
        else:
            out[name] = _number(value, f"{where}.{name}")
    return out


def from_mapping(config: dict, source: str = "plant_config", effects: list[str] | None = None) -> Excavator:
    """The excavator of a bench file's contents; ``effects``: the effects on instead of
    its ``enabled_effects``.

    Raises:
        ValueError: naming ``source`` and the key, for an unknown key, a value that is not a
            finite number, a non-positive shaft speed, an unknown effect or effect
            parameter, an effect on without its values, or an effect's parameter set
            under ``pump`` (its place is ``effects``).
    """
    if not isinstance(config, dict):
        raise ValueError(f"{source}: an excavator bench file is a mapping")
    unknown = sorted(set(config) - KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown}; known: {sorted(KEYS)}")
    settings, enabled = parse_effects(config, EFFECTS, source, "excavator", effects)
    missing = [e for e in enabled if e not in settings]
    if missing:
        raise ValueError(f"{source}: enabled effects {missing} have no values under effects")
    design = pump.PumpDesign(**_fields(pump.PumpDesign, _mapping(config, "pump_design", source),
                                       f"{source}: pump_design"))
    overrides = {}
    for name, value in _mapping(config, "pump", source).items():
        if name not in pump.P:
            raise ValueError(f"{source}: pump.{name} is not a pump parameter; known: {sorted(pump.P)}")
        if name in EFFECT_SLOTS:
            raise ValueError(f"{source}: pump.{name} belongs to an effect: set it under effects")
        overrides[name] = _number(value, f"{source}: pump.{name}")
    p = pump.parameters(design, **overrides)
    for name in POSITIVE:   # what (1)-(4) divide by
        if not p[pump.P[name]] > 0.0:
            raise ValueError(f"{source}: pump.{name} must be > 0, not {p[pump.P[name]]:g}")
    if not 1.0 <= p[pump.P["air_polytropic_index"]] <= 1.4:
        raise ValueError(f"{source}: pump.air_polytropic_index must be 1 (isothermal) .. 1.4 (adiabatic)")
    for name, cls in EFFECTS.items():   # off exactly unless on, then at the file's values
        for slot, neutral in cls.parameters.items():
            p[pump.P[slot]] = settings[name].get(slot, neutral) if name in enabled else neutral
        for slot, value in settings.get(name, {}).items():
            if not (math.isfinite(value) and value >= 0.0):   # every one a magnitude
                raise ValueError(f"{source}: effects: {name}: {slot} = {value!r} must be finite and >= 0")
    front = links.Front(**_fields(links.Front, _mapping(config, "front", source), f"{source}: front"))
    c = machine.cylinder_parameters(front)
    rows = {name: i for i, (name, _unit) in enumerate(vb.CYLINDER)}
    for section, values in _mapping(config, "sections", source).items():
        if section not in vb.SECTIONS:
            raise ValueError(f"{source}: sections.{section} is not a section ({', '.join(vb.SECTIONS)})")
        if not isinstance(values, dict):
            raise ValueError(f"{source}: sections.{section} must be a mapping")
        for name, value in values.items():
            if name not in rows:
                raise ValueError(f"{source}: sections.{section}.{name} is not a section parameter; "
                                 f"known: {sorted(rows)}")
            c[vb.SECTIONS.index(section), rows[name]] = _number(value, f"{source}: sections.{section}.{name}")
    speed = _number(config.get("shaft_speed", 1000.0 * 2.0 * math.pi / 60.0), f"{source}: shaft_speed")
    if not speed > 0.0:
        raise ValueError(f"{source}: shaft_speed must be > 0 rad/s, not {speed}")
    initial = _mapping(config, "initial", source)
    unknown = sorted(set(initial) - set(vb.SECTIONS))
    if unknown:
        raise ValueError(f"{source}: initial: unknown joint(s) {unknown}; known: {list(vb.SECTIONS)}")
    angles = tuple(_number(initial.get(name, machine.START_ANGLES[k]), f"{source}: initial.{name}")
                   for k, name in enumerate(vb.SECTIONS))
    for name, (lo, hi) in (("pc_set", (50e5, 350e5)), ("margin", (5e5, 40e5))):
        value = getattr(design, name)
        if not lo <= value <= hi:
            raise ValueError(f"{source}: pump_design.{name} = {value:g} Pa is outside {lo:g}..{hi:g} Pa")
    g = front.vector()
    lengths, dl = np.empty(3), np.empty((3, 3))
    links.cylinders(np.array(angles), g, lengths, dl)
    for k, name in enumerate(vb.SECTIONS):
        rod = lengths[k] - g[links.CYL_MIN + k]
        if not 0.0 <= rod <= c[k, vb.STROKE]:
            raise ValueError(f"{source}: initial: at these angles the {name} cylinder's rod is at {rod:.3f} m, "
                             f"outside its stroke 0..{c[k, vb.STROKE]:.3f} m")
    return Excavator(p=p, c=c, g=g, shaft_speed=speed, angles=angles, enabled=tuple(enabled),
                     effect_settings=settings)

