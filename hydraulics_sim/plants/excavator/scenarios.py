"""Open-loop command sequences of the excavator as a plant (rows of ``plant.COMMANDS``)."""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.excavator.machine import duty_cycle


def table_2(dt: float = 1e-3, repeats: int = 1) -> np.ndarray:
    """The paper's Table 2 cycle (13 s) as the plant's commands, ``repeats`` times; the
    enable on throughout. Row k is held from k dt to (k + 1) dt, at the openings of the
    step's middle."""
    n = int(round(13.0 / dt))
    one = np.array([[*duty_cycle((k + 0.5) * dt), 1.0] for k in range(n)])
    return np.vstack([one] * repeats)


def identification(duration: float = 24.0, dt: float = 1e-3, seed: int = 0) -> np.ndarray:
    """An operator's joystick strokes, drawn from ``seed``: phases of 0.6-2 s in which each
    section is, independently, closed (half the phases) or opened to 15-100 %, each
    opening of a section the other way from its last (out and back, so the front stays
    in its working range and every cylinder moves both ways), every change ramped over
    0.2 s (a hand, not a step); the enable on after 0.1 s. A stroke may still run a
    cylinder into its end (the PC then cuts the flow): an operator does that too.
    Commands in ``plant.COMMANDS`` order."""
    from hydraulics_sim.plants.excavator.plant import COMMANDS

    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    out = np.zeros((n, len(COMMANDS)))
    start = int(round(0.1 / dt))
    ramp = int(round(0.2 / dt))
    level = np.zeros(3)
    direction = rng.choice([-1.0, 1.0], size=3)   # each section's next opening
    k = start
    while k < n:
        length = int(round(rng.uniform(0.6, 2.0) / dt))
        opened = rng.uniform(size=3) >= 0.5
        target = np.where(opened, direction * rng.uniform(0.15, 1.0, size=3), 0.0)
        direction = np.where(opened, -direction, direction)
        rows = np.arange(k, min(k + length, n))
        blend = np.clip((rows - k + 1) / ramp, 0.0, 1.0)[:, None]
        out[rows, :3] = level + (target - level) * blend
        level = target
        k += length
    out[start:, COMMANDS.index("enable")] = 1.0
    return out
