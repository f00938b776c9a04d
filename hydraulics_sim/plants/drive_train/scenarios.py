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
