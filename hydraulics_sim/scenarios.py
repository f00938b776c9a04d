"""Input sequences for the EP bench (one row per output step, layout.INPUTS order).

These are the excitations the tests, benchmarks and demos share: the slow
triangular current sweep and fast full-stroke displacement of seed 002 sec. 4,
and a mixed bench run with steps, a sweep, load steps and both limit stops.
"""
from __future__ import annotations

import numpy as np

from hydraulics_sim.bench import inputs_from

NOMINAL_SPEED = 157.08  # rad/s, 1500 rpm


def triangle(t: np.ndarray, low: float, high: float, period: float) -> np.ndarray:
    """Triangle from ``low`` up to ``high`` and back, repeating every ``period`` [s]."""
    phase = (t / period) % 1.0
    return low + (high - low) * (1.0 - np.abs(2.0 * phase - 1.0))


def slow_sweep(duration: float = 20.0, dt: float = 1e-3, low_v: float = 0.5, high_v: float = 13.0,
               opening: float = 0.25) -> np.ndarray:
    """Slow triangular valve-voltage sweep (seed 002 Fig. 6): one period over ``duration``."""
    t = np.arange(int(round(duration / dt))) * dt
    return inputs_from({"valve_voltage": triangle(t, low_v, high_v, duration),
                        "drive_speed_setpoint": NOMINAL_SPEED, "load_valve_opening": opening}, t.size)


def full_stroke(duration: float = 1.0, dt: float = 1e-3, opening: float = 0.25) -> np.ndarray:
    """Fast full-stroke displacement both ways (seed 002 Fig. 7): voltage steps 1 V -> 14 V -> 1 V
    after the pressure has built up."""
    t = np.arange(int(round(duration / dt))) * dt
    v = np.where((t >= 0.3) & (t < 0.65), 14.0, 1.0)
    return inputs_from({"valve_voltage": v, "drive_speed_setpoint": NOMINAL_SPEED,
                        "load_valve_opening": opening}, t.size)


def mixed(duration: float = 2.0, dt: float = 1e-3) -> np.ndarray:
    """Steps, a sweep, load steps, both swash stops and cylinder motion in ``duration`` s."""
    t = np.arange(int(round(duration / dt))) * dt
    x = t / duration
    v = np.select([x < 0.15, x < 0.3, x < 0.45, x < 0.7, x < 0.85],
                  [2.0, 16.0, 6.0, 3.0 + 8.0 * (x - 0.45) / 0.25 * 1.0, 0.0], 9.0)
    opening = np.select([x < 0.5, x < 0.75], [0.3, 0.18], 0.4)
    direction = np.select([x < 0.55, x < 0.8], [0.0, 0.6], -0.5)
    return inputs_from({"valve_voltage": v, "drive_speed_setpoint": NOMINAL_SPEED,
                        "load_valve_opening": opening, "directional_valve": direction}, t.size)
