"""Command sequences for the fixed pump line (rows: ``model.INPUTS``, one per step)."""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.fixed_pump_line.model import INPUTS


def identification(duration: float = 24.0, dt: float = 1e-3, seed: int = 0, block_s: float = 4.0) -> np.ndarray:
    """An open-loop identification run in blocks of ``block_s``: even blocks are step
    sequences (held 0.3-0.8 s), odd blocks smooth two-tone sweeps, both over the drive
    speed 80-200 rad/s and the load valve 0.35-1.0 (about 5 bar to the 250 bar relief),
    so that training (steps) and held-out blocks (sweeps) see the same operating range
    with different excitation. Enabled throughout after 0.1 s."""
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    speed, opening = np.empty(n), np.empty(n)
    per_block = int(round(block_s / dt))
    for start in range(0, n, per_block):
        sl = slice(start, min(n, start + per_block))
        tb = t[sl] - t[start]
        if (start // per_block) % 2 == 0:
            k = start
            while k < sl.stop:
                hold = int(round(rng.uniform(0.3, 0.8) / dt))
                speed[k:min(k + hold, sl.stop)] = rng.uniform(80.0, 200.0)
                opening[k:min(k + hold, sl.stop)] = rng.uniform(0.35, 1.0)
                k += hold
        else:
            f1, f2 = rng.uniform(0.3, 0.8), rng.uniform(1.0, 2.5)
            speed[sl] = 140.0 + 60.0 * np.sin(2 * np.pi * f1 * tb + rng.uniform(0, 2 * np.pi))
            opening[sl] = 0.675 + 0.325 * np.sin(2 * np.pi * f2 * tb + rng.uniform(0, 2 * np.pi))
    enable = (t >= 0.1).astype(float)
    out = np.empty((n, len(INPUTS)))
    out[:, INPUTS.index("drive_speed_setpoint")] = speed
    out[:, INPUTS.index("load_valve_opening")] = opening
    out[:, INPUTS.index("enable")] = enable
    return out
