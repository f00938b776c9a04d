"""The EP pump bench (:mod:`hydraulics_sim.plants.ep_bench.bench`) as a step-by-step plant for the sim node."""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.ep_bench import solver
from hydraulics_sim.plants.ep_bench.bench import Bench
from hydraulics_sim.plants.ep_bench import model as ep_bench
from hydraulics_sim.plants.ep_bench.layout import INPUTS, N_STATES
from hydraulics_sim.plants.ep_bench.bench import sensor_model


class EPBenchPlant:
    """One output step per :meth:`step`, the same solver and Jacobian policy as
    :func:`hydraulics_sim.plants.ep_bench.solver.simulate`, so a node run equals an offline run.

    Args:
        params: a bench file's contents (config/ep_bench/bench.yaml); optional keys
            ``sensor_seed`` (noise seed) and ``dt`` (step used for the sensor delay).
    """

    command_names = INPUTS
    dither_command = "valve_voltage"   # the proportional valve's amplifier dithers its voltage

    def __init__(self, params: dict) -> None:
        self.bench = Bench.from_mapping(params, "plant_config")
        self.p = self.bench.parameter_vector()
        self.dt = float(params.get("dt", 1e-3))
        self.settings = {name: self.bench.effect_values(name) for name in self.bench.enabled
                         if name.startswith("sensor_")}
        self.seed = int(params.get("sensor_seed", 0))
        self.sensors_model = sensor_model(self.settings, self.dt, self.seed)
        self.sensor_names = self.sensors_model.names
        self.rtol = solver.DEFAULT_RTOL
        self.atol = solver.model_atol(solver.atol_for(self.rtol), self.p)  # as solver.simulate does
        self.reset()
        self.step(np.zeros(len(INPUTS)), self.dt)  # compile / load the numba cache now, not in the first tick
        self.reset()

    def reset(self) -> None:
        self.y = self.bench.initial_state()
        self.t = 0.0
        self.k = 0
        self.h = self.dt
        self.rejected = 0
        self.u_ref = np.zeros(len(INPUTS))
        self.work, self.jac, self.w, self.piv, self.factored = solver.workspace(N_STATES)
        self.out = np.empty(ep_bench.OUT_WIDTH)
        self.sensors_model = sensor_model(self.settings, self.dt, self.seed)
        ep_bench.outputs(self.y, np.zeros(len(INPUTS)), self.p, self.out)
        self._measured = self.sensors_model.sample(self.out[:ep_bench.N_OUTPUTS])

    def step(self, command: np.ndarray, dt: float) -> None:
        u = np.ascontiguousarray(command, dtype=float)
        if self.k == 0:
            self.u_ref[:] = u
        refresh = solver.needs_refresh(self.k, u, self.u_ref, self.rejected, self.p)
        self.h, _substeps, self.rejected = solver.step(
            self.t, self.y, u, self.p, dt, self.h, self.atol, self.rtol, self.work, self.jac, self.w,
            self.piv, refresh, self.factored, u, self.out, False)
        self.t += dt
        self.k += 1
        ep_bench.outputs(self.y, u, self.p, self.out)
        self._measured = self.sensors_model.sample(self.out[:ep_bench.N_OUTPUTS])

    def sensors(self) -> np.ndarray:
        return self._measured

    def true_outputs(self) -> dict[str, float]:
        """The plant's true values (no sensor effects), by output name."""
        return dict(zip(ep_bench.OUTPUTS, self.out[:ep_bench.N_OUTPUTS]))
