"""Seed 000's excavator step by step: the compiled model of :mod:`.machine` and solver of
:mod:`.solver` behind the plant contract (:class:`hydraulics_sim.plants.Plant`).

Commands: the three sections' valve openings (an operator's joystick signals, -1..1, +:
extend the cylinder) and the enable. Disabled, or a non-finite command: every section
closed (the closed centre holds the front, the pump goes to standby). Sensors: what an
instrumented machine carries: the pump and LS pressures, the swash angle, both chamber
pressures and the rod position of each cylinder.
"""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.excavator import machine, pump, solver
from hydraulics_sim.plants.excavator import valve_block as vb
from hydraulics_sim.plants.excavator.bench import Excavator, from_mapping

COMMANDS = ("boom_valve", "arm_valve", "bucket_valve", "enable")
SENSORS = machine.SENSORS
# 2 s at 1 ms under the safe command from the held start: the pump settles at standby and
# the chambers at the pressures that hold the front (the rods creep by leakage only)
SETTLE_STEPS = 2000


class ExcavatorPlant:
    """The load-sensing pump, the valve block and the front (see the module).

    Args:
        params: a bench file's contents (``config/excavator/bench.yaml``) or an
            :class:`Excavator`.
    """

    sensor_names = SENSORS
    command_names = COMMANDS
    dither_command = None   # proportional section valves driven by the joystick: no dither modelled

    def __init__(self, params: dict | Excavator) -> None:
        self.machine = params if isinstance(params, Excavator) else from_mapping(params, "plant_config")
        m = self.machine
        self.rtol = solver.DEFAULT_RTOL
        self.atol = solver.DEFAULT_ATOL.copy()
        self.work = solver.Workspace()
        self._age = np.full(1, -1, dtype=np.int64)
        self._u = np.zeros(machine.N_INPUTS)
        self._u[machine.U_OMEGA] = m.shaft_speed
        self._dy = np.empty(machine.N_STATES)
        self._values = np.empty(len(SENSORS))
        self.rest = m.hold_state()
        h = 1e-3
        for _ in range(SETTLE_STEPS):
            h, _substeps, _rejected = solver.step(self.rest, self._u, m.p, m.c, m.g, 1e-3, h, self.atol, self.rtol,
                                                  solver.FD_STEPS, *self.work.args(), self._age)
        if not np.all(np.isfinite(self.rest)):
            raise ValueError("plant_config: the excavator does not come to rest at its initial angles")
        self.reset()

    def reset(self) -> None:
        self.y = self.rest.copy()
        self.t = 0.0
        self.h = 1e-3
        self._age[0] = -1
        self._u[:3] = 0.0
        self._outputs()

    def _outputs(self) -> None:
        m = self.machine
        machine.rhs(self.y, self._u, m.p, m.c, m.g, self._dy, self.work.q, self.work.out, self.work.model)
        machine.sensor_values(self.y, self.work.out, m.p, self._values)

    def step(self, command: np.ndarray, dt: float) -> None:
        command = np.asarray(command, dtype=float)
        if command.shape != (len(COMMANDS),) or not np.all(np.isfinite(command)) or not command[3] >= 0.5:
            self._u[:3] = 0.0   # disabled, or a command that is none: every section closed
        else:
            self._u[:3] = np.clip(command[:3], -1.0, 1.0)
        m = self.machine
        self.h, _substeps, _rejected = solver.step(self.y, self._u, m.p, m.c, m.g, dt, max(self.h, dt / 64),
                                                   self.atol, self.rtol, solver.FD_STEPS, *self.work.args(),
                                                   self._age)
        self.t += dt
        self._outputs()

    def sensors(self) -> np.ndarray:
        return self._values.copy()

    def true_outputs(self) -> dict[str, float]:
        out = dict(zip(machine.STATE_NAMES, self.y.tolist()))
        out.update(zip(SENSORS, self._values.tolist()))
        out["soil_force"] = float(self.work.out[machine.OUT_SOIL])
        for k, s in enumerate(vb.SECTIONS):
            out[f"{s}_cylinder_force"] = float(self.work.out[machine.OUT_FORCE + k])
        return out
