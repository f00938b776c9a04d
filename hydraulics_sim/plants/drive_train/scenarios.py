"""Open-loop input sequences of the drive train (rows of layout.INPUTS at ``dt``)."""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.drive_train.layout import INPUTS, U

# (end time [s], primary valve [V], secondary valve [V], engine torque request [N*m],
#  secondary shaft speed at the end [rad/s]) of each phase; the speed ramps linearly
DRIVE_CYCLE = (
    (0.5, 6.0, 0.0, 40.0, 20.0),      # idle, vehicle creeping
    (3.0, 9.0, -6.0, 150.0, 200.0),   # accelerate: the secondary motors (phi_2 < 0)
    (6.0, 7.0, -3.0, 80.0, 200.0),    # cruise
    (9.0, 1.0, 5.0, 0.0, 40.0),       # brake: the secondary pumps (phi_2 > 0), the primary destrokes
    (10.0, 3.0, 0.0, 20.0, 40.0),     # roll
)


def drive_cycle(dt: float = 1e-3, start_speed: float = 20.0) -> np.ndarray:
    """The open-loop cycle of :data:`DRIVE_CYCLE`: accelerate, cruise, brake with the
    secondary as a pump, roll; every command held per phase, the vehicle's speed (the
    secondary's shaft) a ramp. Enable on throughout."""
    end = DRIVE_CYCLE[-1][0]
    t = (np.arange(round(end / dt)) + 1) * dt
    u = np.zeros((t.size, len(INPUTS)))
    u[:, U["enable"]] = 1.0
    begin, speed = 0.0, start_speed
    for stop, v1, v2, torque, speed_end in DRIVE_CYCLE:
        rows = (t > begin) & (t <= stop + 1e-12)
        u[rows, U["valve_voltage_1"]] = v1
        u[rows, U["valve_voltage_2"]] = v2
        u[rows, U["engine_torque_request"]] = torque
        u[rows, U["secondary_shaft_speed"]] = speed + (speed_end - speed) * (t[rows] - begin) / (stop - begin)
        begin, speed = stop, speed_end
    return u


def identification(duration: float = 24.0, dt: float = 1e-3, seed: int = 0) -> np.ndarray:
    """Open-loop excitation of the drive train as a plant (its four commands, in
    ``plant.COMMANDS`` order): held phases of 0.4-1.5 s, each with its own primary valve
    voltage (3-10 V), secondary valve voltage (motoring, -7..-2 V, in 7 of 10 phases, so
    that the vehicle moves; pumping, 1..6 V, in the others) and engine torque request
    (60-200 N m), drawn from ``seed``; the enable on after 0.1 s."""
    from hydraulics_sim.plants.drive_train.plant import COMMANDS

    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    out = np.zeros((n, len(COMMANDS)))
    k = int(round(0.1 / dt))
    while k < n:
        length = int(round(rng.uniform(0.4, 1.5) / dt))
        out[k:k + length, COMMANDS.index("valve_voltage_1")] = rng.uniform(3.0, 10.0)
        motoring = rng.uniform() < 0.7
        out[k:k + length, COMMANDS.index("valve_voltage_2")] = rng.uniform(-7.0, -2.0) if motoring else \
            rng.uniform(1.0, 6.0)
        out[k:k + length, COMMANDS.index("engine_torque_request")] = rng.uniform(60.0, 200.0)
        k += length
    out[int(round(0.1 / dt)):, COMMANDS.index("enable")] = 1.0
    return out
