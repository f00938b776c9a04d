"""Offline closed loop: a controller and a simulated plant stepped together at a fixed
rate, and the figures a test engineer asks of a step response."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class Trace:
    """Time [s], set point, measured and true values, and commands of a run."""

    time: np.ndarray
    setpoint: np.ndarray
    measured: dict[str, np.ndarray]
    true: dict[str, np.ndarray]
    command: dict[str, np.ndarray]


def run(plant, control: Callable[[int, dict[str, float]], tuple[float, dict[str, float]]], steps: int,
        dt: float = 1e-3) -> Trace:
    """Step ``plant`` (a :class:`hydraulics_sim.plants.Plant`) ``steps`` times.
    ``control(k, measured)`` returns ``(setpoint, command)`` with command values by the
    plant's command names. ``true`` holds the plant's true outputs where it has them
    (``true_outputs()``), else its sensors."""
    names = tuple(plant.command_names)
    truth = getattr(plant, "true_outputs", None) or (lambda: dict(zip(plant.sensor_names, plant.sensors())))
    measured_log, true_log, command_log, setpoints = [], [], [], []
    measured = dict(zip(plant.sensor_names, plant.sensors()))
    for k in range(steps):
        setpoint, command = control(k, measured)
        u = np.array([command[name] for name in names])
        plant.step(u, dt)
        measured = dict(zip(plant.sensor_names, plant.sensors()))
        measured_log.append(plant.sensors().copy())
        true_log.append(list(truth().values()))
        command_log.append(u)
        setpoints.append(setpoint)
    true_names = list(truth())
    return Trace(time=(np.arange(steps) + 1) * dt, setpoint=np.array(setpoints),
                 measured={n: np.array(measured_log)[:, i] for i, n in enumerate(plant.sensor_names)},
                 true={n: np.array(true_log)[:, i] for i, n in enumerate(true_names)},
                 command={n: np.array(command_log)[:, i] for i, n in enumerate(names)})


def step_figures(time: np.ndarray, value: np.ndarray, start: float, end: float, before: float,
                 target: float, settle_window: float = 0.2) -> dict[str, float]:
    """Overshoot [% of the step], steady-state error [units], 10-90 % rise time [s]
    of the step from ``before`` to ``target`` that begins at ``start`` and lasts until ``end``."""
    window = (time >= start) & (time < end)
    t, v = time[window] - start, value[window]
    step = target - before
    direction = np.sign(step)
    overshoot = max(0.0, float(np.max(direction * (v - target)))) / abs(step) * 100.0
    steady = v[t >= (end - start) - settle_window]
    rise_10 = np.argmax(direction * (v - before) >= 0.1 * abs(step))
    rise_90 = np.argmax(direction * (v - before) >= 0.9 * abs(step))
    return {"overshoot_pct": overshoot, "steady_state_error": float(np.mean(steady) - target),
            "rise_time_s": float(t[rise_90] - t[rise_10]) if rise_90 > rise_10 else float("nan")}


def band(value: np.ndarray, reference: np.ndarray) -> float:
    """Half-width of the band the value stays in around the reference: max |v - r|."""
    return float(np.max(np.abs(value - reference)))
