"""The smallest physically meaningful bench: a fixed-displacement pump driven at
a speed-controlled shaft speed, feeding a rigid line volume that is loaded by a
proportional throttle valve and protected by a relief valve.

States: line pressure ``p`` [Pa], shaft speed ``omega`` [rad/s].

Equations:
- Pressure build-up in a control volume, seed 000 (SAE 2011-01-2278) Eq. (1),
  with constant density and a rigid volume: ``dp/dt = beta/V * (Q_p - Q_L - Q_r)``
  [Pa/s] (``beta`` [Pa], ``V`` [m^3], flows [m^3/s]).
- Throttle flow, seed 000 Eq. (2) divided by the density:
  ``Q_L = Cd * A_max * u * sqrt(2 |p| / rho) * sign(p)`` [m^3/s], opening ``u`` in [0, 1].
- Ideal pump flow ``Q_p = D * omega / (2 pi)`` [m^3/s], ``D`` in m^3/rev.
- Relief valve, linear above its cracking pressure:
  ``Q_r = G_r * max(p - p_crack, 0)`` [m^3/s] (textbook characteristic).
- Speed-controlled drive as a first-order lag ``d omega/dt = (omega_ref - omega)/tau``.

Integration: backward Euler over each step (L-stable, so the stiff pressure
state is stable at any step), solved exactly: the throttle term is linear in
``s = sqrt(p)``, so each branch of the relief characteristic gives a quadratic.
The effects (pump leakage, entrained air, drive speed droop) are in :mod:`.model`.
"""
from __future__ import annotations

import math

import numpy as np

from hydraulics_sim.plants.fixed_pump_line import model
from hydraulics_sim.plants.fixed_pump_line.bench import FixedPumpBench


class FixedPumpLine:
    """Fixed pump + line volume + throttle + relief (see module docstring), one step at a
    time through the compiled step of :mod:`.model` (the diagnosis replays the same).

    Args:
        params: a bench file's contents (``config/fixed_pump_line/bench.yaml``): the nominal
            values ``displacement_m3_per_rev``, ``line_volume_m3``, ``bulk_modulus_pa``,
            ``density_kg_m3``, ``discharge_coefficient``, ``load_valve_area_m2``,
            ``relief_crack_pa``, ``relief_gradient_m3_s_pa``, ``drive_time_constant_s``,
            ``initial_pressure_pa``; its ``enabled_effects`` are on at their ``effects`` sizes.
    """

    sensor_names = model.OUTPUTS
    command_names = model.INPUTS
    dither_command = None   # no proportional valve

    def __init__(self, params: dict) -> None:
        self.bench = FixedPumpBench.from_mapping(params, "plant_config")
        self.p = dict(self.bench.physics)
        self.vector = self.bench.parameter_vector()
        self._y = np.zeros(2)
        self._out = np.zeros(4)
        # what the rig's transducers read: saturated at their ranges in the plant's signal
        # table (the diagnosis replays it so: a reading beyond a range is no rig's)
        from hydraulics_hil.signals import load_signal_table
        from hydraulics_sim.plants.fixed_pump_line import SIGNALS

        table = load_signal_table(SIGNALS)
        self._low = np.array([table.by_name(n).minimum for n in self.sensor_names])
        self._high = np.array([table.by_name(n).maximum for n in self.sensor_names])
        # compile / load the numba cache now, not in the sim node's first tick (a slow first
        # step puts catch-up bursts into the first seconds of samples)
        model.step(np.zeros(2), self.vector, 0.0, 1.0, 0.0, 1e-3, np.zeros(4))
        self.reset()

    def reset(self) -> None:
        self._y[:] = self.bench.initial_state()
        self._out[:] = 0.0
        self._out[0] = self._y[0]

    @property
    def pressure(self) -> float:
        return float(self._y[0])

    @pressure.setter
    def pressure(self, value: float) -> None:
        self._y[0] = value

    @property
    def omega(self) -> float:
        return float(self._y[1])

    def throttle_coefficient(self, opening: float) -> float:
        """``k`` in ``Q_L = k sqrt(p)`` [m^3/s/Pa^0.5] (seed 000 Eq. (2))."""
        u = min(max(opening, 0.0), 1.0)
        return self.p["discharge_coefficient"] * self.p["load_valve_area_m2"] * u * math.sqrt(
            2.0 / self.p["density_kg_m3"])

    def pump_flow(self, omega: float) -> float:
        return self.p["displacement_m3_per_rev"] * omega / (2.0 * math.pi)

    def relief_flow(self, pressure: float) -> float:
        return self.p["relief_gradient_m3_s_pa"] * max(pressure - self.p["relief_crack_pa"], 0.0)

    def step(self, command: np.ndarray, dt: float) -> None:
        omega_ref, opening, enable = (float(c) for c in command)
        model.step(self._y, self.vector, omega_ref, opening, enable, dt, self._out)

    def sensors(self) -> np.ndarray:
        return np.clip(self._out, self._low, self._high)
