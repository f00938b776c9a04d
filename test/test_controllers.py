"""Controllers on the simulated reference bench with spool friction, the
configured effects and sensor noise (offline closed loop, 1 kHz)."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d

from hydraulics_ctrl.angle import Dither, EPModel, ModelBasedAngleController, PIDAngleController
from hydraulics_ctrl.closed_loop import run, step_figures
from hydraulics_ctrl.loop import load_phases
from hydraulics_ctrl.pid import PID
from hydraulics_ctrl.pressure import FlowLossMap, ModelBasedPressureController, PIDPressureController
from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants import make_plant

SPEED = 157.08
DITHER = (5.0, 100.0)  # V, Hz: enough spool force against the static friction through the coil lag


@pytest.fixture(scope="module")
def bench():
    cfg = load_yaml("ep_bench/bench.yaml")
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
    c0, c_p, c_pw = loss.coefficients
    assert c_pw == 0.0  # one speed in the data: the speed term is not identifiable
    assert c_p == pytest.approx(leak["leak_p"] + leak["leak_pw"] * SPEED, rel=0.1)  # leakage slope [m^3/(s Pa)]


def pressure_run(bench, kind: str, loss: FlowLossMap):
    """80 bar, a load step at 3 s (opening 0.4 -> 0.3), a set-point step to 100 bar at 6 s."""
    p = bench["parameters"]
    model = EPModel.from_bench(bench)
    outer = (PIDPressureController(2e-8, 1e-6, integration_zone=math.inf) if kind == "pid" else
             ModelBasedPressureController(full_displacement(bench), p["line_volume"], p["bulk_modulus"], loss))
    inner = ModelBasedAngleController(model, bandwidth=20.0, integral_gain=3.0, setpoint_rate=20.0,
                                      dither=Dither(*DITHER))
    plant = make_plant("ep_bench", bench)

    def control(k, m):
        p_ref = 80e5 if k < 6000 else 100e5
        opening = 0.4 if k < 3000 else 0.3
        return p_ref, command(inner.update(outer.update(p_ref, m, 1e-3), m, 1e-3), opening)

    return run(plant, control, 8000)


NOISE_DRAWS = range(5)  # sensor-noise seeds: the figures must hold for each draw, not for a lucky one


def test_pressure_control_under_load_steps(bench):
    """Band = max |p_true - p_ref| once settled (last 0.5 s before each change and at
    the end), same definition for both controllers, over five sensor-noise draws (a
    controller's band is the widest of its runs). Overshoot: how far the true pressure
    rises above the new set point after the 80 -> 100 bar step; "without overshoot"
    is read as never leaving the settled band (0.03 MPa) on the far side."""
    bands = {"pid": [], "model": []}
    overshoot = {"pid": [], "model": []}
    for seed in NOISE_DRAWS:
        draw = {**bench, "sensor_seed": seed}
        loss = flow_loss_from_calibration(draw)
        for kind in ("pid", "model"):
            trace = pressure_run(draw, kind, loss)
            error = trace.true["pump_pressure"] - trace.setpoint
            windows = [(2.5, 3.0), (5.5, 6.0), (7.5, 8.0)]
            bands[kind].append(max(np.max(np.abs(error[(trace.time >= a) & (trace.time < b)])) for a, b in windows))
            after_step = trace.time >= 6.0
            overshoot[kind].append(float(np.max(trace.true["pump_pressure"][after_step]) - 100e5))
    assert max(bands["model"]) <= 0.03e6, bands
    assert max(bands["model"]) * 3 <= max(bands["pid"]), bands
    assert max(overshoot["model"]) <= 0.03e6, overshoot  # the PID: 6.2 bar
    assert min(overshoot["pid"]) > 3 * max(overshoot["model"]), overshoot


@pytest.mark.parametrize("phases, says", [
    ([{"duration_s": -4.0, "pressure_setpoint": 8e6}], "phase 1 needs a duration_s >= 0"),
    ([{"pressure_setpoint": 8e6}], "phase 1 needs a duration_s >= 0"),
    ([{"duration_s": 1.0}, {"duration_s": 1.0, "pressure_setpont": 1e7}], "phase 2 sets unknown value 'pressure_setpont'"),
    ([{"duration_s": 1.0, "pressure_setpoint": float("nan")}], "pressure_setpoint = nan is not finite"),
    ([{"duration_s": "long"}], "duration_s = 'long' is not a number"),
    (["4 s at 80 bar"], "phase 1 is not a mapping"),
    ([], "has no phases"),
])
def test_a_scenario_is_checked_whole_before_the_run(phases, says):
    """A misspelt value used to pass the load and stop the controller when its phase came."""
    with pytest.raises(ValueError, match=re.escape(says)):
        load_phases({"phases": phases})
    good = load_phases({"phases": [{"duration_s": 2.0, "pressure_setpoint": 8e6, "load_valve_opening": 0.4}]})
    assert good[0].duration_s == 2.0 and good[0].values == {"pressure_setpoint": 8e6, "load_valve_opening": 0.4}


def test_the_control_loop_refuses_a_bench_file_with_impossible_line_parameters():
    """A negative line volume (or a zero bulk modulus) in the controller's bench file turned
    the pressure law's feed-forward around without a word; it is refused, naming it."""
    import copy

    from hydraulics_ctrl.controller_node import PARAMETERS
    from hydraulics_ctrl.loop import ControlLoop
    from hydraulics_hil.signals import load_signal_table

    cfg = {name: default for name, (default, _help) in PARAMETERS.items()}
    bench = load_yaml("ep_bench/bench.yaml")
    ControlLoop(load_signal_table(), cfg, bench)   # the shipped file is fine
    for key, value in (("line_volume", -1.0e-3), ("bulk_modulus", 0.0), ("piston_area", float("nan"))):
        bad = copy.deepcopy(bench)
        bad["parameters"][key] = value
        with pytest.raises(ValueError, match=f"{key} = "):
            ControlLoop(load_signal_table(), cfg, bad)


def test_replay_refuses_a_recording_whose_commands_no_rig_takes(tmp_path):
    """A -500 V valve command in a recording (a damaged file, a wrong unit) was simulated."""
    from hydraulics_hil.csvio import write_csv
    from hydraulics_hil.signals import load_signal_table
    from hydraulics_sim.replay import main as replay

    table = load_signal_table()
    n = 100
    columns = {"time": np.arange(n) * 1e-3}
    columns.update({s.name: np.full(n, s.safe) for s in table.of("command")})
    columns["valve_voltage"][40] = -500.0
    write_csv(columns, tmp_path / "rec.csv")
    assert replay([str(tmp_path / "rec.csv"), str(tmp_path / "sim.csv")]) == 2
    assert not (tmp_path / "sim.csv").exists()


def test_a_sample_older_than_its_maximum_age_by_its_stamp_is_refused():
    """A valid sample that arrives now but was measured 50 ms ago (by its stamp) is refused
    as stale_sample at the default 20 ms, the last valid sample stays in force, and once
    none is fresh for the sensor timeout the command is the safe state; a stamp from the
    future (a clock off) is refused too; without an age (lockstep) nothing is judged."""
    from hydraulics_ctrl.controller_node import PARAMETERS
    from hydraulics_ctrl.loop import ControlLoop
    from hydraulics_hil.signals import load_signal_table

    cfg = {name: default for name, (default, _help) in PARAMETERS.items()}
    assert cfg["sample_max_age_s"] == 0.02 and cfg["sensor_timeout_s"] == 0.02
    table = load_signal_table()
    loop = ControlLoop(table, cfg, load_yaml("ep_bench/bench.yaml"))
    loop.set_setpoint("pressure_setpoint", 8.0e6)
    sample = {"pump_pressure": 5.0e6, "swash_angle": 0.1, "drive_speed": 157.0, "load_flow": 3.0e-4,
              "control_pressure": 2.0e6}
    names, values = list(sample), list(sample.values())
    assert loop.on_sensors(names, values, 0.0, age_s=0.001) is None
    assert not loop.safe and loop.cycle(0.0, 1e-3) != table.safe_command()
    assert loop.on_sensors(names, values, 0.010, age_s=0.050) == "stale_sample"
    assert loop.last_sensor_time == 0.0                          # the valid one of t = 0 stays in force
    assert loop.cycle(0.010, 1e-3) != table.safe_command()       # ... until the sensor timeout
    assert loop.on_sensors(names, values, 0.025, age_s=0.0201) == "stale_sample"
    assert loop.cycle(0.025, 1e-3) == table.safe_command() and loop.safe
    assert loop.on_sensors(names, values, 0.026, age_s=-0.05) == "stamp_in_future"
    assert loop.on_sensors(names, values, 0.027, age_s=math.nan) == "stale_sample"
    assert loop.rejected["stale_sample"] == 3 and loop.rejected["stamp_in_future"] == 1
    assert loop.on_sensors(names, values, 0.028, age_s=0.019) is None
    assert loop.cycle(0.028, 1e-3) != table.safe_command() and not loop.safe
    assert loop.on_sensors(names, values, 0.029) is None         # no age: not judged
    for bad in (-0.01, math.inf, math.nan):
        with pytest.raises(ValueError, match="sample_max_age_s"):
            ControlLoop(table, {**cfg, "sample_max_age_s": bad}, load_yaml("ep_bench/bench.yaml"))
