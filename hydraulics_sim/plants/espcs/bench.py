"""The ESPCS bench file as an object (``config/espcs/bench.yaml``): nominal values (SI),
the pump's gap geometry summed into its leakage coefficient (or a measured
``pump_leakage_coefficient_m3_s_pa`` in its place), the effects' sizes, the
effects on in the sim, the tolerances of the nominal values and the initial pressure.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from hydraulics_sim.effect import parse_effects
from hydraulics_sim.plants.espcs import model

GAP_KEYS = ("viscosity_pa_s", "pistons", "slipper_film_m", "slipper_radii_m", "piston_diameter_m", "piston_gap_m",
            "piston_contact_m", "piston_eccentricity", "port_plate_angle_rad", "port_plate_gap_m",
            "port_plate_radii_m", "port_plate_coefficient")


def gap_leakage(gaps: Mapping) -> dict[str, float]:
    """The laminar leakage coefficients [m^3/(s Pa)] of the pump's three gaps (seed 001
    sec. 3.2), each per pascal of the pressure across it; the pistons on the high-pressure
    kidney (half of them) leak, as do their slippers:

    - slipper, Eq. (13): ``Q = pi h^3 dp / (6 mu ln(r2/r1))`` per slipper (flow between
      parallel discs);
    - piston, Eq. (14): ``Q = pi d delta^3 dp (1 + 1.5 eps^2) / (12 mu L)`` per piston
      (an eccentric annulus; the seed prints ``eps 3``, the textbook factor is
      ``1 + 1.5 eps^2``, which is 2.5 at full eccentricity as it must be);
    - port plate, Eq. (15): ``Q = alpha delta^3 dp / (6 mu C_e) (1/ln(r12/r11) +
      1/ln(r14/r13))`` (the inner and outer sealing lands of the kidney).
    """
    mu, n = float(gaps["viscosity_pa_s"]), float(gaps["pistons"])
    r1, r2 = (float(r) for r in gaps["slipper_radii_m"])
    r11, r12, r13, r14 = (float(r) for r in gaps["port_plate_radii_m"])
    h, delta, delta3 = float(gaps["slipper_film_m"]), float(gaps["piston_gap_m"]), float(gaps["port_plate_gap_m"])
    eps = float(gaps["piston_eccentricity"])
    if not (0 < r1 < r2 and 0 < r11 < r12 < r13 < r14 and 0 <= eps <= 1 and min(mu, n, h, delta, delta3) > 0):
        raise ValueError("pump_gaps: radii must rise (r1 < r2; r11 < r12 < r13 < r14), 0 <= eccentricity <= 1 "
                         "and every size be positive")
    high = n / 2.0
    slipper = high * math.pi * h ** 3 / (6.0 * mu * math.log(r2 / r1))
    piston = high * math.pi * float(gaps["piston_diameter_m"]) * delta ** 3 * (1.0 + 1.5 * eps ** 2) / (
        12.0 * mu * float(gaps["piston_contact_m"]))
    plate = float(gaps["port_plate_angle_rad"]) * delta3 ** 3 / (6.0 * mu * float(gaps["port_plate_coefficient"])) * (
        1.0 / math.log(r12 / r11) + 1.0 / math.log(r14 / r13))
    return {"slipper": slipper, "piston": piston, "port_plate": plate, "total": slipper + piston + plate}


@dataclass
class ESPCSBench:
    physics: dict[str, float]
    effect_settings: dict[str, dict[str, float]] = field(default_factory=dict)
    enabled: tuple[str, ...] = ()
    initial_pressure: float = 0.0
    tolerances: dict[str, tuple[float, float]] = field(default_factory=dict)
    gaps: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_mapping(cls, raw: Mapping, source: str = "<bench>", effects: list[str] | None = None) -> ESPCSBench:
        """Raises ValueError naming ``source`` and the key on a missing, non-positive or
        unknown value."""
        if not isinstance(raw.get("pump_gaps"), Mapping):
            raise ValueError(f"{source}: espcs: pump_gaps (the pump's gap geometry, {', '.join(GAP_KEYS)}) is missing")
        missing = [k for k in GAP_KEYS if k not in raw["pump_gaps"]]
        if missing:
            raise ValueError(f"{source}: espcs: pump_gaps lacks {missing}")
        try:
            gaps = gap_leakage(raw["pump_gaps"])
        except (TypeError, ValueError) as err:
            raise ValueError(f"{source}: espcs: {err}") from None
        values = dict(raw)
        # the gaps' sum, unless the file gives a measured coefficient (a rig whose pump was
        # flow-tested: that value stands, the gap geometry is only documentation then)
        values.setdefault("pump_leakage_coefficient_m3_s_pa", gaps["total"])
        zero_ok = {"cylinder_external_leakage_m3_s_pa", "motor_damping_n_m_s", "load_damping_n_s_m", "check_crack_pa"}
        missing = [k for k in model.NOMINAL if k not in values]
        if missing:
            raise ValueError(f"{source}: espcs: missing parameters {missing}")
        physics = {}
        for key in model.NOMINAL:
            try:
                physics[key] = float(values[key])
            except (TypeError, ValueError):
                raise ValueError(f"{source}: espcs: {key} must be a number, not {values[key]!r}") from None
            if not (physics[key] > 0 or (key in zero_ok and physics[key] == 0.0)):
                raise ValueError(f"{source}: espcs: {key} must be positive, got {physics[key]}")
        if physics["annulus_area_m2"] >= physics["piston_area_m2"]:
            raise ValueError(f"{source}: espcs: annulus_area_m2 must be below piston_area_m2")
        settings, enabled = parse_effects(raw, model.EFFECTS, source, "ESPCS", effects)
        tolerances = {}
        for key, band in (raw.get("tolerances") or {}).items():
            if key not in physics or len(band) != 2 or not float(band[0]) <= physics[key] <= float(band[1]):
                raise ValueError(f"{source}: tolerances: {key} must be a nominal value with a band [low, high] "
                                 f"around it ({physics.get(key)})")
            tolerances[key] = (float(band[0]), float(band[1]))
        return cls(physics, settings, enabled, float(raw.get("initial_pressure_pa", 0.0)), tolerances, gaps)

    @classmethod
    def from_config(cls, name: str = "espcs/bench.yaml", effects: list[str] | None = None) -> ESPCSBench:
        from hydraulics_hil.paths import config_file, load_yaml

        path = config_file(name)
        return cls.from_mapping(load_yaml(path), str(path), effects)

    def effect_values(self, name: str) -> dict[str, float]:
        values = model.EFFECTS[name].neutral()
        if name in self.enabled:
            values.update(self.effect_settings.get(name, {}))
        return values

    def with_effects(self, effects: list[str], **scales: float) -> ESPCSBench:
        """The same bench with ``effects`` on, each at its size times ``scales[name]`` (1)."""
        settings = {k: dict(v) for k, v in self.effect_settings.items()}
        for name, s in scales.items():
            settings[name] = {k: v * s for k, v in settings[name].items()}
        return ESPCSBench(dict(self.physics), settings, tuple(effects), self.initial_pressure,
                          dict(self.tolerances), dict(self.gaps))

    def parameter_vector(self) -> np.ndarray:
        return model.parameter_vector(self.physics, {name: self.effect_values(name) for name in self.enabled})

    def initial_state(self) -> np.ndarray:
        return model.equilibrium_state(self.parameter_vector(), self.initial_pressure)
