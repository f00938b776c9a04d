"""The ESPCS (seed 001) as a rig over CAN: its virtual rig on its own DBC
(config/espcs/rig.dbc) in the lockstep HIL loop, driven by its open-loop identification
scenario; the recording replayed through the plant; and a rig effect the diagnosis is not
told of named from it, with its size."""
from __future__ import annotations

import cantools
import numpy as np
import pytest

from hydraulics_can.lockstep_hil import run
from hydraulics_hil.paths import config_file, load_yaml
from hydraulics_sim.replay import replay

SENSORS = ("motor_speed", "motor_current", "pump_pressure_a", "pump_pressure_b", "cylinder_pressure_1",
           "cylinder_pressure_2", "cylinder_position")


def _scales() -> dict[str, float]:
    db = cantools.database.load_file(str(config_file("espcs/rig.dbc")))
    return {s.name: float(s.scale) for m in db.messages if m.name.startswith("RIG_SENSORS") for s in m.signals}


def test_a_lockstep_hil_recording_of_the_servo_pump_replays_within_half_a_dbc_step():
    bench = load_yaml("espcs/bench.yaml")
    columns = run(bench, open_loop_s=6.0, seed=2)
    assert columns["time"].size == 6000
    # it ran loaded: the chamber pressure up to several MPa, the piston moved
    assert np.nanmax(columns["cylinder_pressure_1"]) > 5e6 and np.nanmax(columns["cylinder_position"]) > 5e-3
    # the rig echoes what it applied, at the DBC's resolution
    assert np.allclose(columns["applied_motor_speed_setpoint"][1:], columns["motor_speed_setpoint"][:-1], atol=0.006)
    simulated = replay(columns, bench)
    scales = _scales()
    for name in SENSORS:
        recorded = columns[name]
        assert np.all(np.isfinite(recorded)), name
        error = np.abs(simulated[name] - recorded)
        assert error.max() <= 0.5 * scales[name] * (1 + 1e-6), (name, error.max() / scales[name])
        if name not in ("pump_pressure_b", "cylinder_pressure_2"):   # (the low side barely moves)
            # one sample off in time is well outside it (6x): the rows are aligned, not merely close
            assert np.abs(simulated[name][1:] - recorded[:-1]).max() > 3 * scales[name], name


@pytest.mark.slow
@pytest.mark.parametrize("effect,size", [("pump_leakage", 2.0), ("cylinder_friction", 1.6)])
def test_a_hidden_effect_of_the_servo_pump_rig_is_named_with_its_size(tmp_path, effect, size):
    """A worn pump (the gaps leak 60 % more: twice the bench file's typical 30 %), or seals
    that rub 1.6x the map of Appendix A: the diagnosis, told nothing, names it at its size
    from the lockstep HIL recording. (The rig here is the project's own model: this checks
    the chain, CAN to verdict, not the diagnosis's power on a rig it did not write.)"""
    from hydraulics_hil.csvio import write_csv
    from hydraulics_sim.diagnosis import diagnose

    rig = load_yaml("espcs/bench.yaml")
    rig["effects"][effect] = {k: v * size for k, v in rig["effects"][effect].items()}
    rig["enabled_effects"] = sorted(set(rig["enabled_effects"]) | {effect})
    columns = run(rig, open_loop_s=14.0, seed=5)
    write_csv(columns, tmp_path / "rig.csv", "espcs/signals.yaml")
    result = diagnose(tmp_path / "rig.csv", "espcs/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "effect" and result.outcome["named"] == [effect], result.headline()
    scale = next(r for r in result.ranking if r["candidate"] == effect)["scale"]
    assert scale == pytest.approx(size, rel=0.1), result.ranking[:3]
    assert result.summary()["how_far"]["shrink_pct"] > 85


def test_the_compound_control_holds_each_set_point_over_can_in_lockstep():
    """The controller core's servo-pump law (the compound control, designed on the bench
    file) commands the virtual rig over its DBC: the chamber pressure ends each phase of
    config/espcs/scenario_pressure.yaml within 20 kPa of its set point (the DBC's
    pressure resolution is 500 Pa), and the commands stay inside the drive's range."""
    columns = run(load_yaml("espcs/bench.yaml"), "espcs/scenario_pressure.yaml")
    t = columns["time"]
    assert t.size == 12000
    for end, setpoint in ((3.0, 3.0e6), (6.0, 6.0e6), (9.0, 8.0e6), (12.0, 4.0e6)):
        held = (t > end - 0.5) & (t < end - 0.01)
        assert abs(float(np.mean(columns["cylinder_pressure_1"][held])) - setpoint) < 2e4, (end, setpoint)
    assert np.all(np.abs(columns["motor_speed_setpoint"][np.isfinite(columns["motor_speed_setpoint"])]) <= 314.0)


def test_a_resolution_limited_channel_counts_its_quantisation_as_noise():
    """A slow ramp read over a 500 Pa step repeats its samples most of the time: its
    quantisation error (uniform, q / sqrt(12) rms) is its noise; a noisy channel's
    samples rarely repeat and get no such floor."""
    from hydraulics_sim.diagnosis.metrics import resolution_noise

    t = np.arange(20000) * 1e-3
    slow = np.round((1e6 + 3e3 * t) / 500.0) * 500.0
    noisy = np.round((1e6 + 2e4 * np.random.default_rng(0).standard_normal(t.size)) / 500.0) * 500.0
    floor = resolution_noise(np.column_stack([slow, noisy]))
    assert floor[0] == pytest.approx(500.0 / np.sqrt(12.0)) and floor[1] == 0.0
    assert np.std(slow - (1e6 + 3e3 * t)) == pytest.approx(floor[0], rel=0.05)
