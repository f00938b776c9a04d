"""Command sequences for the ESPCS (rows: ``model.INPUTS``, one per step).

The plant integrates the pump's flow into pressure (a closed chamber on a spring load),
so a speed command alone would run the pressure into the relief valve or down to the
accumulator's. The identification run therefore asks for a pressure profile and
commands the speed that delivers its flow on the bench file's model: the oil's and the
spring load's compliance ``C_h dp/dt``, the three gaps' and the piston's leakage, and the
dead zone (28) of the bench file's maps when it is on. A rig that differs from the
model drifts off the profile, which is what the gap diagnosis reads.
"""
from __future__ import annotations

import math

import numpy as np

from hydraulics_sim.plants.espcs.model import INPUTS


def pressure_profile(duration: float, dt: float, seed: int, block_s: float = 4.0) -> np.ndarray:
    """Chamber-1 pressure [Pa] in blocks of ``block_s``: even blocks steps between 2 and 8
    MPa (held 0.4-1.0 s, ramped at 5-15 MPa/s), odd blocks two-tone sweeps about 5 MPa;
    from 1 MPa (the charged low side) at the start."""
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    target = np.empty(n)
    per_block = int(round(block_s / dt))
    for start in range(0, n, per_block):
        sl = slice(start, min(n, start + per_block))
        if (start // per_block) % 2 == 0:
            k = start
            while k < sl.stop:
                hold = int(round(rng.uniform(0.4, 1.0) / dt))
                target[k:min(k + hold, sl.stop)] = rng.uniform(2.0e6, 8.0e6)
                k += hold
        else:
            tb = t[sl] - t[start]
            f1, f2 = rng.uniform(0.3, 0.8), rng.uniform(1.5, 3.0)
            target[sl] = 5.0e6 + 2.0e6 * np.sin(2 * np.pi * f1 * tb + rng.uniform(0, 2 * np.pi)) \
                + 0.6e6 * np.sin(2 * np.pi * f2 * tb + rng.uniform(0, 2 * np.pi))
    # each step ramped at a random rate (5-15 MPa/s), starting from 1 MPa
    out = np.empty(n)
    value, rate = 1.0e6, 1.0e7
    for k in range(n):
        if k == 0 or target[k] != target[k - 1]:
            rate = rng.uniform(5.0e6, 1.5e7)
        value += float(np.clip(target[k] - value, -rate * dt, rate * dt))
        out[k] = value
    return out


def identification(duration: float = 24.0, dt: float = 1e-3, seed: int = 0, bench=None) -> np.ndarray:
    """The speed set points [rad/s] that deliver :func:`pressure_profile`'s flow on
    ``bench`` (default: the shipped bench file) and the enable, on after 0.1 s."""
    from hydraulics_sim.plants.espcs import maps
    from hydraulics_sim.plants.espcs.bench import ESPCSBench

    bench = ESPCSBench.from_config() if bench is None else bench
    p = bench.physics
    profile = pressure_profile(duration, dt, seed)
    t = np.arange(profile.size) * dt
    slope = np.gradient(profile, dt)
    low = bench.initial_pressure
    capacitance = (p["dead_volume_1_m3"] + p["port_volume_m3"]) / p["bulk_modulus_pa"] \
        + p["piston_area_m2"] ** 2 / p["load_stiffness_n_m"]
    across = np.maximum(profile - low, 0.0)
    flow = capacitance * slope + (p["pump_leakage_coefficient_m3_s_pa"] + p["cylinder_internal_leakage_m3_s_pa"]) * across
    d = p["displacement_m3_per_rev"] / (2 * math.pi)
    scale = bench.effect_values("pump_dead_zone")["dead_zone_scale"]
    if scale:
        grid, forward, _ = maps.hold_speed_table()
        flow += scale * np.maximum(d * np.interp(across, grid, forward) - p["pump_leakage_coefficient_m3_s_pa"] * across, 0.0)
    speed = np.clip(flow / d, -p["max_speed_rad_s"], p["max_speed_rad_s"])
    enable = (t >= 0.1).astype(float)
    speed[enable == 0.0] = 0.0
    out = np.empty((profile.size, len(INPUTS)))
    out[:, INPUTS.index("motor_speed_setpoint")] = speed
    out[:, INPUTS.index("enable")] = enable
    return out
