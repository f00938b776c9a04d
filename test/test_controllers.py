"""Controllers on the simulated reference bench with spool friction, the
configured effects and sensor noise (offline closed loop, 1 kHz)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d

from hydraulics_ctrl.angle import Dither, EPModel, ModelBasedAngleController, PIDAngleController
from hydraulics_ctrl.closed_loop import run, step_figures
from hydraulics_ctrl.pid import PID
from hydraulics_ctrl.pressure import FlowLossMap, ModelBasedPressureController, PIDPressureController
from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants import make_plant

SPEED = 157.08
DITHER = (5.0, 100.0)  # V, Hz: enough spool force against the static friction through the coil lag


@pytest.fixture(scope="module")
def bench():
    cfg = load_yaml("bench_ep.yaml")
    cfg["enabled_effects"] = list(cfg["enabled_effects"]) + ["spool_friction", "sensor_noise"]
    cfg["effects"]["sensor_noise"] = {"relative_std": 0.0005}  # 0.05 % of range: 22 kPa on pressure
    return cfg


def command(voltage, opening):
    return {"valve_voltage": voltage, "drive_speed_setpoint": SPEED, "load_valve_opening": opening,
            "directional_valve": 0.0, "enable": 1.0}


def test_pid_anti_windup_and_limits():
    pid = PID(kp=1.0, ki=10.0, u_min=-1.0, u_max=1.0)
    for _ in range(1000):
        assert pid.update(5.0, 1e-3) == 1.0  # saturated: the integrator must not run away
    assert pid.integral < 0.1
    assert pid.update(-0.5, 1e-3) < 0.0  # so it leaves saturation at once when the error turns
    with pytest.raises(ValueError):
        pid.update(math.nan, 1e-3)


@pytest.mark.parametrize("kind", ["pid", "model"])
def test_angle_steps_10_to_90_percent(bench, kind):
    model = EPModel.from_bench(bench)
    if kind == "pid":
        controller = PIDAngleController(model.swash_max_angle, kp=1.0, ki=100.0, integration_zone=10.0,
                                        dither=Dither(*DITHER))
    else:
        controller = ModelBasedAngleController(model, bandwidth=20.0, integral_gain=3.0, setpoint_rate=20.0,
                                               dither=Dither(*DITHER))
    plant = make_plant("ep_bench", bench)

    def setpoint(k):
        return 0.1 if k < 1000 else (0.9 if k < 2000 else 0.1)

    trace = run(plant, lambda k, m: (setpoint(k), command(controller.update(setpoint(k), m, 1e-3), 0.15)), 3000)
    alpha = uniform_filter1d(trace.true["displacement_ratio"], 10, mode="nearest")  # mean over a dither period
    up = step_figures(trace.time, alpha, 1.0, 2.0, 0.1, 0.9)
    down = step_figures(trace.time, alpha, 2.0, 3.0, 0.9, 0.1)
    for figures in (up, down):
        assert figures["overshoot_pct"] <= 2.0, (up, down)
        assert abs(figures["steady_state_error"]) <= 0.005, (up, down)
    if kind == "model":
        assert up["rise_time_s"] < 0.1 and down["rise_time_s"] < 0.1, (up, down)


def flow_loss_from_calibration(bench) -> FlowLossMap:
    """Identify the pump's flow loss from a staircase of angles and loads."""
    p = bench["parameters"]
    model = EPModel.from_bench(bench)
    inner = ModelBasedAngleController(model, bandwidth=20.0, integral_gain=3.0, setpoint_rate=20.0,
                                      dither=Dither(*DITHER))
    points = [(a, o) for a in (0.4, 0.6, 0.8) for o in (0.3, 0.5, 0.8)]
    plant = make_plant("ep_bench", bench)
    trace = run(plant, lambda k, m: (points[k // 600][0], command(
        inner.update(points[k // 600][0], m, 1e-3), points[k // 600][1])), 600 * len(points))
    steady = np.concatenate([np.arange(j * 600 + 400, j * 600 + 600) for j in range(len(points))])
    alpha = np.tan(trace.measured["swash_angle"]) / math.tan(p["swash_max_angle"])
    return FlowLossMap.identify(trace.measured["pump_pressure"][steady], trace.measured["drive_speed"][steady],
                                alpha[steady], trace.measured["pump_flow"][steady], full_displacement(bench))


def full_displacement(bench) -> float:
    p = bench["parameters"]
    return 2 * p["n_pistons"] * p["piston_pitch_radius"] * p["piston_area"] * math.tan(p["swash_max_angle"])


def test_identified_flow_loss_matches_the_configured_leakage(bench):
    """The map identified from data recovers the pump's volumetric loss (seed 002 (9))."""
    loss = flow_loss_from_calibration(bench)
    leak = bench["effects"]["volumetric_loss"]
    for pressure in (5e6, 1e7, 2e7):
        truth = leak["leak_p"] * pressure + leak["leak_pw"] * pressure * SPEED
        assert loss(pressure, SPEED) == pytest.approx(truth, abs=0.25 * truth + 5e-6)


def test_pressure_control_under_load_steps(bench):
    """Both controllers hold the pressure through load steps; the model-based one
    (flow feed-forward, seed 001) holds it in a narrower band."""
    p = bench["parameters"]
    model = EPModel.from_bench(bench)
    loss = flow_loss_from_calibration(bench)

    def scenario(k):
        t = k * 1e-3
        return (80e5 if t < 2.0 else 120e5), (0.4 if t < 1.0 else 0.3 if t < 1.5 else 0.4 if t < 2.5 else 0.3)

    bands = {}
    for kind, outer in (("pid", PIDPressureController(2e-8, 1e-6, integration_zone=math.inf)),
                        ("model", ModelBasedPressureController(full_displacement(bench), p["line_volume"],
                                                               p["bulk_modulus"], loss))):
        inner = ModelBasedAngleController(model, bandwidth=20.0, integral_gain=3.0, setpoint_rate=20.0,
                                          dither=Dither(*DITHER))
        plant = make_plant("ep_bench", bench)

        def control(k, m, outer=outer, inner=inner):
            p_ref, opening = scenario(k)
            return p_ref, command(inner.update(outer.update(p_ref, m, 1e-3), m, 1e-3), opening)

        trace = run(plant, control, 3000)
        settled = (trace.time >= 0.7) & (trace.time < 1.0)
        bands[kind] = np.max(np.abs(trace.true["pump_pressure"][settled] - trace.setpoint[settled]))
        final = (trace.time >= 2.8)
        assert abs(np.mean(trace.true["pump_pressure"][final]) - 120e5) < 2e5, kind
    assert bands["model"] < 0.6 * bands["pid"], bands
    assert bands["model"] < 0.06e6, bands
