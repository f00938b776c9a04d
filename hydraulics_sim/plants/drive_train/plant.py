"""Seed 002's drive train step by step: the compiled model of :mod:`.model` and solver of
:mod:`.solver` behind the plant contract (:class:`hydraulics_sim.plants.Plant`)."""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.drive_train import model, solver
from hydraulics_sim.plants.drive_train.layout import INPUTS, N_STATES, U
from hydraulics_sim.plants.drive_train.train import DriveTrain

COMMANDS = ("valve_voltage_1", "valve_voltage_2", "engine_torque_request", "enable")
# 30 s at 1 ms from the nominal rest state: the secondary's centred plate creeps (its valve's
# dead band leaks), 0.012 of the DBC's bit per step after 3 s, 1e-4 after 30 s
SETTLE_STEPS = 30_000
SENSORS = ("high_pressure", "swash_angle_1", "swash_angle_2", "control_pressure_1", "control_pressure_2",
           "primary_shaft_speed", "secondary_shaft_speed", "coil_current_1", "coil_current_2")


class DriveTrainPlant:
    """The two units, the coupling volume, the engine and the vehicle (its file's
    ``vehicle_mass`` must be > 0: on a rig the secondary's speed is the vehicle's, not a
    command).

    Args:
        params: a drive-train file's contents (``config/drive_train/train.yaml``); a
            top-level ``enabled_effects`` replaces both units' effects.
    """

    sensor_names = SENSORS
    command_names = COMMANDS
    dither_command = None   # (two valves: the virtual rig dithers one command; the units' spool friction is off)

    def __init__(self, params: dict | DriveTrain) -> None:
        self.train = params if isinstance(params, DriveTrain) else DriveTrain.from_mapping(params, "plant_config")
        if not self.train.train["vehicle_mass"] > 0:
            raise ValueError("plant_config: the drive train as a plant needs its vehicle (vehicle_mass > 0)")
        self.p = self.train.parameter_vector()
        self.rtol = solver.DEFAULT_RTOL
        self.atol = solver.DEFAULT_ATOL.copy()
        self.work, self.jac, self.w, self.piv = solver.workspace()
        self._u = np.zeros(len(INPUTS))
        self._index = [U[name] for name in COMMANDS]
        self._out = np.empty(model.N_OUTPUTS)
        self._scratch = np.empty(N_STATES)
        self._sensors = [model.OUTPUTS.index(name) for name in SENSORS]
        # the state the plant rests in under the safe command (every input 0): the units'
        # control pressures charged from the high side, plates and spools settled. A rig's
        # first sample is one step on from where it starts: a start off this equilibrium
        # (the control pressures at 0) made that step differ from the replay's first by
        # 11 kPa (11 bits of the DBC) and then every step on
        self.rest = self.train.initial_state()
        h = 1e-3
        for _ in range(SETTLE_STEPS):   # (~0.25 s here)
            h, _substeps, _rejected = solver.step(0.0, self.rest, self._u, self.p, 1e-3, max(h, 1e-3 / 64),
                                                  self.atol, self.rtol, self.work, self.jac, self.w, self.piv)
        self.reset()

    def reset(self) -> None:
        self.y = self.rest.copy()
        self.t = 0.0
        self.h = 1e-3
        self._u[:] = 0.0
        model.outputs(self.y, self._u, self.p, self._out, self._scratch)

    def step(self, command: np.ndarray, dt: float) -> None:
        command = np.asarray(command, dtype=float)
        if not np.all(np.isfinite(command)):
            command = np.zeros(len(COMMANDS))   # a non-finite command is none: every input at its safe 0
        self._u[self._index] = command
        self.h, _substeps, _rejected = solver.step(self.t, self.y, self._u, self.p, dt, max(self.h, dt / 64),
                                                   self.atol, self.rtol, self.work, self.jac, self.w, self.piv)
        self.t += dt
        model.outputs(self.y, self._u, self.p, self._out, self._scratch)

    def sensors(self) -> np.ndarray:
        return self._out[self._sensors].copy()

    def true_outputs(self) -> dict[str, float]:
        return dict(zip(model.OUTPUTS, self._out.tolist()))
