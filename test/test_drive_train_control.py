"""Torque control of seed 002's drive train (issue 28): the cascade PID baseline and the
model-based law (hydraulics_ctrl/drive_train.py) closed loop on the plant with its
vehicle, over the benchmark's driver cycle (accelerate 700 N m at the wheels, cruise 200,
brake -500, roll; hydraulics_app/benchmarks/drive_train.py)."""
from __future__ import annotations

import numpy as np
import pytest

from hydraulics_app.benchmarks.drive_train import PRESSURE_LIMIT_PA, run_cycle


@pytest.fixture(scope="module")
def runs():
    return {kind: run_cycle(kind) for kind in ("pid", "model")}


def test_neither_law_takes_the_pressure_to_the_relief(runs):
    """The relief cracks at 35 MPa: neither law gets there (their shared cut-off ends the
    primary's stroke into the high side at 33 MPa). Measured: PID 33.7, model 33.1 MPa."""
    for kind, r in runs.items():
        assert r["max_pressure_pa"] < PRESSURE_LIMIT_PA, (kind, r["max_pressure_pa"])
        assert np.all(r["pressure"] >= 1.99e6), kind   # never under the low side (make-up valves)


def test_the_model_based_law_tracks_the_wheel_torque_at_least_twice_as_well(runs):
    """RMS wheel-torque error over the cycle: model-based at most half the cascade's
    (measured 15.9 against 87.7 N m, 5.5x) and under 40 N m (6 % of the 700 N m request);
    its peak error under the cascade's (105 against 494 N m)."""
    pid, model = runs["pid"], runs["model"]
    assert model["rms_error_nm"] <= 0.5 * pid["rms_error_nm"], (model["rms_error_nm"], pid["rms_error_nm"])
    assert model["rms_error_nm"] < 40.0
    assert model["peak_error_nm"] < pid["peak_error_nm"]


def test_braking_the_secondary_pumps_and_the_primary_stops_feeding_the_high_side(runs):
    """At -500 N m (11.5-14 s) the model-based law swivels the secondary to pump (positive
    angle) while the primary's stroke goes to zero and over centre (its flow into the high
    side stops; at these low speeds the units' own losses take the braking power: the
    engine's request stays near 0, measured 0.6-15 N m), and the wheels get the braking
    torque within 15 % RMS; accelerating (3-7 s), the secondary motors."""
    r = runs["model"]
    t = r["time"]
    braking, accelerating = (t > 11.5) & (t < 14.0), (t > 3.0) & (t < 7.0)
    assert np.median(r["swash_angle_2"][braking]) > 0.05 and np.median(r["swash_angle_2"][accelerating]) < -0.1
    assert np.median(r["swash_angle_1"][braking]) < 0.01 and np.min(r["swash_angle_1"][braking]) < 0.0
    assert np.max(r["engine_torque_request"][braking]) < 50.0
    error = r["wanted"][braking] - r["wheel"][braking]
    assert np.sqrt(np.mean(error ** 2)) < 0.15 * 500.0, np.sqrt(np.mean(error ** 2))


def test_the_controller_nodes_core_runs_the_drive_trains_law():
    """ControlLoop (the controller node's core) with the drive train's file: a wheel torque
    set point is limited to the node's bounds, a valid sample gives the four commands
    (enable on), and while the plant echoes enable 0 every command is held at 0."""
    from hydraulics_ctrl.controller_node import PARAMETERS
    from hydraulics_ctrl.loop import ControlLoop
    from hydraulics_hil.paths import load_yaml
    from hydraulics_hil.signals import load_signal_table

    cfg = {name: default for name, (default, _help) in PARAMETERS.items()}
    table = load_signal_table("drive_train/signals.yaml")
    loop = ControlLoop(table, cfg, load_yaml("drive_train/train.yaml"))
    assert loop.set_setpoint("wheel_torque_setpoint", 5000.0) and loop.setpoint["wheel_torque_setpoint"] == 1000.0
    sample = {"high_pressure": 2.0e7, "swash_angle_1": 0.1, "swash_angle_2": -0.1, "primary_shaft_speed": 160.0,
              "secondary_shaft_speed": 50.0, "applied_enable": 1.0}
    assert loop.on_sensors(list(sample), list(sample.values()), 0.0) is None
    command = loop.cycle(0.0, 1e-3)
    assert set(command) == set(table.names("command")) and command["enable"] == 1.0
    assert command["valve_voltage_2"] < 0.0   # propulsion: the secondary swivels to motor
    sample["applied_enable"] = 0.0
    loop.on_sensors(list(sample), list(sample.values()), 0.001)
    held = loop.cycle(0.001, 1e-3)
    assert held["valve_voltage_1"] == held["valve_voltage_2"] == held["engine_torque_request"] == 0.0
