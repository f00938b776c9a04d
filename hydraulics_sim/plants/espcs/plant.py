"""The ESPCS (seed 001) step by step: the compiled model of :mod:`.model` behind the
plant contract (:class:`hydraulics_sim.plants.Plant`)."""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.espcs import model
from hydraulics_sim.plants.espcs.bench import ESPCSBench


class ESPCSPlant:
    """Servo motor, fixed pump, cylinder and accumulator of seed 001 (:mod:`.model`).

    Args:
        params: a bench file's contents (``config/espcs/bench.yaml``); its
            ``enabled_effects`` are on at their ``effects`` sizes.
    """

    sensor_names = model.OUTPUTS
    command_names = model.INPUTS
    dither_command = None   # a speed-controlled drive: no proportional valve to dither

    def __init__(self, params: dict | ESPCSBench) -> None:
        self.bench = params if isinstance(params, ESPCSBench) else ESPCSBench.from_mapping(params, "plant_config")
        self.vector = self.bench.parameter_vector()
        self.tables = model.Tables()
        self._t = (self.tables.hold_p, self.tables.hold_forward, self.tables.hold_reverse,
                   self.tables.friction_v, self.tables.friction_f)
        self._y = np.zeros(len(model.STATES))
        self._out = np.zeros(len(model.OUTPUTS) + len(model.EXTRA))
        # compile / load the numba cache now, not in a node's first tick
        model.step(self.bench.initial_state(), self.vector, *self._t, 0.0, 0.0, 1e-3, self._out)
        self.reset()

    def reset(self) -> None:
        self._y[:] = self.bench.initial_state()
        self._out[:] = 0.0
        self._out[2:6] = self._y[[7, 10, 8, 9]]
        self._out[6] = self._y[12]
        self._out[7] = self._y[11]

    @property
    def state(self) -> np.ndarray:
        return self._y.copy()

    def step(self, command: np.ndarray, dt: float) -> None:
        setpoint, enable = (float(c) for c in command)
        if not np.isfinite(setpoint):
            setpoint, enable = 0.0, 0.0   # a non-finite set point is no command: torque off
        model.step(self._y, self.vector, *self._t, setpoint, enable, dt, self._out)

    def sensors(self) -> np.ndarray:
        return self._out[:len(model.OUTPUTS)].copy()

    def true_outputs(self) -> dict[str, float]:
        return dict(zip(model.OUTPUTS + model.EXTRA, self._out.tolist()))
