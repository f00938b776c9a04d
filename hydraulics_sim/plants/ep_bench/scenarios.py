"""Input sequences for the EP bench (one row per output step, layout.INPUTS order).

These are the excitations the tests, benchmarks and demos share: the slow
triangular current sweep and fast full-stroke displacement of seed 002 sec. 4,
and a mixed bench run with steps, a sweep, load steps and both limit stops.
"""
from __future__ import annotations

import numpy as np

from hydraulics_sim.plants.ep_bench.bench import inputs_from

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


def _steps(rng: np.random.Generator, t: np.ndarray, low: float, high: float, dwell: tuple[float, float]) -> np.ndarray:
    """Piecewise-constant levels drawn in [low, high], each held for a random dwell [s]."""
    out = np.empty_like(t)
    start = 0
    while start < t.size:
        n = max(1, int(round(rng.uniform(*dwell) / (t[1] - t[0]))))
        out[start:start + n] = rng.uniform(low, high)
        start += n
    return out


def _smooth(rng: np.random.Generator, t: np.ndarray, low: float, high: float, f_max: float) -> np.ndarray:
    """A multisine in [low, high]: four random frequencies up to ``f_max`` [Hz], random phases."""
    freqs = rng.uniform(0.2, f_max, 4)
    phases = rng.uniform(0, 2 * np.pi, 4)
    wave = sum(np.sin(2 * np.pi * f * t + ph) for f, ph in zip(freqs, phases)) / 4.0
    wave = (wave - wave.min()) / max(wave.max() - wave.min(), 1e-12)
    return low + (high - low) * wave


def identification(duration: float = 24.0, dt: float = 1e-3, seed: int = 0, block_s: float = 4.0,
                   dither_v: float = 0.0, dither_hz: float = 100.0) -> np.ndarray:
    """An open-loop identification run for the gap diagnosis, in blocks of ``block_s``:
    even blocks are step sequences, odd blocks smooth multisines of every command
    (valve voltage 1-14 V, load valve 0.15-0.6, drive speed 1100-1800 rpm, short
    cylinder strokes both ways), so that a training split of the step blocks and
    a held-out split of the smooth blocks see different excitation of the same
    operating range. An optional dither (``dither_v`` at ``dither_hz``, seed 002's
    rig practice against spool friction) rides on the valve voltage; it is off by
    default: 5 V at 100 Hz costs the solver 3-6x the time and cuts the stick-slip
    sensitivity of a spool with friction only about 8x (a 1 um difference in spool
    position still moves the swash angle by ~1e-3 rad rms instead of 8e-3 rad).
    Deterministic for a given ``seed``."""
    rng = np.random.default_rng(seed)
    n_block = int(round(block_s / dt))
    n = int(round(duration / dt))
    columns = {k: np.empty(n) for k in ("valve_voltage", "load_valve_opening", "drive_speed_setpoint",
                                        "directional_valve")}
    rpm = np.pi / 30.0
    for b, start in enumerate(range(0, n, n_block)):
        tb = np.arange(min(n_block, n - start)) * dt
        end = start + tb.size
        if b % 2 == 0:
            columns["valve_voltage"][start:end] = _steps(rng, tb, 1.0, 14.0, (0.15, 0.5))
            columns["load_valve_opening"][start:end] = _steps(rng, tb, 0.15, 0.6, (0.4, 1.0))
            columns["drive_speed_setpoint"][start:end] = _steps(rng, tb, 1100 * rpm, 1800 * rpm, (0.8, 1.5))
            stroke = np.zeros(tb.size)
            for k, t0 in enumerate(np.arange(0.5, block_s - 0.5, 1.0)):  # pulses, alternating direction
                stroke[(tb >= t0) & (tb < t0 + 0.25)] = 0.4 if k % 2 == 0 else -0.4
            columns["directional_valve"][start:end] = stroke
        else:
            columns["valve_voltage"][start:end] = _smooth(rng, tb, 1.0, 14.0, 4.0)
            columns["load_valve_opening"][start:end] = _smooth(rng, tb, 0.15, 0.6, 1.0)
            columns["drive_speed_setpoint"][start:end] = _smooth(rng, tb, 1100 * rpm, 1800 * rpm, 0.5)
            columns["directional_valve"][start:end] = 0.4 * np.sin(2 * np.pi * 1.0 * tb) * (np.abs(np.sin(np.pi * tb / block_s)) > 0.2)
    t = np.arange(n) * dt
    columns["valve_voltage"] = np.clip(columns["valve_voltage"] + dither_v * np.sin(2 * np.pi * dither_hz * t),
                                       -24.0, 24.0)
    return inputs_from(columns, n)
