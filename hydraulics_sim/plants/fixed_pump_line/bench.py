"""The fixed pump line's bench file as an object: nominal values, the effects on in the
sim, the effects' reference magnitudes and the tolerances of the nominal values.

A bench file (``config/fixed_pump_line/bench.yaml``) holds the nominal values at its top
level (:data:`.model.NOMINAL`, SI), ``initial_pressure_pa``, and optionally
``effects`` (effect -> its parameters: the size a diagnosis fits its scale from),
``enabled_effects`` (those the sim has on, at those sizes) and ``tolerances``.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from hydraulics_sim.effect import parse_effects
from hydraulics_sim.plants.fixed_pump_line import model


@dataclass
class FixedPumpBench:
    physics: dict[str, float]
    effect_settings: dict[str, dict[str, float]] = field(default_factory=dict)
    enabled: tuple[str, ...] = ()
    initial_pressure: float = 0.0

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str = "<bench>", effects: list[str] | None = None) -> FixedPumpBench:
        """Raises ValueError naming ``source`` and the key on a missing, non-positive or
        unknown value."""
        missing = [k for k in model.NOMINAL if k not in raw]
        if missing:
            raise ValueError(f"{source}: fixed_pump_line: missing parameters {missing}")
        physics = {}
        for key in model.NOMINAL:
            try:
                physics[key] = float(raw[key])
            except (TypeError, ValueError):
                raise ValueError(f"{source}: fixed_pump_line: {key} must be a number, not {raw[key]!r}") from None
            if not physics[key] > 0:
                raise ValueError(f"{source}: fixed_pump_line: {key} must be positive, got {physics[key]}")
        settings, enabled = parse_effects(raw, model.EFFECTS, source, "fixed pump line", effects)
        return cls(physics, settings, enabled, float(raw.get("initial_pressure_pa", 0.0)))

    def effect_values(self, name: str) -> dict[str, float]:
        """The effect's parameters as the sim runs it: configured if on, else neutral."""
        values = model.EFFECTS[name].neutral()
        if name in self.enabled:
            values.update(self.effect_settings.get(name, {}))
        return values

    def parameter_vector(self) -> np.ndarray:
        return model.parameter_vector(self.physics, {name: self.effect_values(name) for name in self.enabled})

    def initial_state(self) -> np.ndarray:
        return np.array([self.initial_pressure, 0.0])
