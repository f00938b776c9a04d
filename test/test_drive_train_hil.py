"""Seed 002's drive train as a rig over CAN (issue 28): its virtual rig on its own DBC
(config/drive_train/rig.dbc) in the lockstep HIL loop, commanded by its open-loop
identification scenario; the recording replayed through the plant; the plant's contract."""
from __future__ import annotations

import cantools
import numpy as np
import pytest

from hydraulics_can.lockstep_hil import run
from hydraulics_can.protocol import RigProtocol
from hydraulics_hil.paths import config_file, load_yaml
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants import make_plant, plant_files
from hydraulics_sim.replay import replay


def _scales() -> dict[str, float]:
    db = cantools.database.load_file(str(config_file("drive_train/rig.dbc")))
    return {s.name: float(s.scale) for m in db.messages if m.name.startswith("RIG_SENSORS") for s in m.signals}


def test_a_lockstep_hil_recording_of_the_drive_train_replays_within_half_a_dbc_step():
    """The rig's nine sensors go over CAN at the DBC's resolution, so the replay of the
    commands the rig applied must meet every recorded sample within half a bit of its
    signal (the plant starts from the rest it settles in under the safe command: the
    rig's first sample is one step on from there), and a sample off in time is far
    outside it. The run moves: the secondary motors and pumps, the vehicle rolls."""
    bench = load_yaml("drive_train/train.yaml")
    columns = run(bench, open_loop_s=6.0, seed=2)
    assert columns["time"].size == 6000
    assert np.nanmin(columns["swash_angle_2"]) < -0.1 < 0.1 < np.nanmax(columns["swash_angle_2"])
    assert np.nanmax(columns["high_pressure"]) > 2.0e7 and np.nanmax(columns["secondary_shaft_speed"]) > 3.0
    simulated = replay(columns, bench)
    scales = _scales()
    for name in make_plant("drive_train", bench).sensor_names:
        recorded = columns[name]
        assert np.all(np.isfinite(recorded)), name
        error = np.abs(simulated[name] - recorded)
        assert error.max() <= 0.5 * scales[name] * (1 + 1e-6), (name, error.max() / scales[name])
        if name != "secondary_shaft_speed":   # (the vehicle's speed moves under a bit per ms)
            assert np.abs(simulated[name][1:] - recorded[:-1]).max() > 10 * scales[name], name


def test_the_drive_trains_protocol_carries_its_plant():
    """The plant's commands and sensors are the DBC's (the virtual rig checks the same at
    start), the command frame's safe state is the signal table's, and the bus at 1 kHz
    stays under 80 %."""
    files = plant_files("drive_train")
    table = load_signal_table(files.signals)
    protocol = RigProtocol(files.dbc, table)
    plant = make_plant("drive_train", load_yaml(files.bench))
    assert set(plant.command_names) == set(table.names("command")) <= set(protocol.signal_of)
    assert set(plant.sensor_names) == set(protocol.sensor_signal_names) - set(table.echoes())
    assert set(table.echoes().values()) == set(plant.command_names)   # every command echoed
    rates = {m: 1000.0 for m in protocol.sensor_messages} | {"HOST_COMMAND": 1000.0, "RIG_STATUS": 100.0,
                                                             "HOST_HEARTBEAT": 100.0}
    assert protocol.bus_load(rates) < 0.8, protocol.bus_load(rates)
    assert table.safe_command() == {"valve_voltage_1": 0.0, "valve_voltage_2": 0.0, "engine_torque_request": 0.0,
                                    "enable": 0.0}


def test_a_non_finite_command_puts_the_drive_train_plant_into_its_safe_state():
    """NaN in any command: the plant takes every input at 0 (no valve current, no torque
    request, disabled) instead of integrating NaN."""
    plant = make_plant("drive_train", load_yaml("drive_train/train.yaml"))
    for _ in range(500):
        plant.step(np.array([8.0, -5.0, 150.0, 1.0]), 1e-3)
    plant.step(np.array([np.nan, -5.0, 150.0, 1.0]), 1e-3)
    assert np.all(np.isfinite(plant.sensors()))
    current = plant.sensor_names.index("coil_current_1")
    before = plant.sensors()[current]
    for _ in range(50):
        plant.step(np.array([np.inf, 0.0, 0.0, 1.0]), 1e-3)
    assert abs(plant.sensors()[current]) < 0.5 * abs(before), (before, plant.sensors()[current])   # decays: R/L


def test_the_plant_needs_its_vehicle():
    bench = load_yaml("drive_train/train.yaml")
    bench["train"] = {**bench["train"], "vehicle_mass": 0.0}
    with pytest.raises(ValueError, match="needs its vehicle"):
        make_plant("drive_train", bench)


def test_the_wheel_torque_control_drives_the_rig_over_can_in_lockstep():
    """The controller core (ControlLoop with the drive train's model-based law, as the
    controller node runs it) on config/drive_train/scenario_drive.yaml, over the DBC in
    lockstep: accelerating the secondary motors and the van gains speed, braking it pumps
    and the van slows, the engine is held near its 160 rad/s, the pressure stays below the
    35 MPa relief. Measured: 29.3-31.4 MPa accelerating, secondary median -0.275 / +0.168 rad."""
    cols = run(load_yaml("drive_train/train.yaml"), scenario="drive_train/scenario_drive.yaml")
    t = cols["time"]
    assert t.size == 16000 and np.all(np.isfinite(cols["high_pressure"][1:]))
    phase = lambda a, b: (t >= a) & (t < b)   # noqa: E731
    speed = cols["secondary_shaft_speed"]
    assert np.nanmedian(cols["swash_angle_2"][phase(3, 7)]) < -0.1 and speed[6990] > speed[2010] + 20.0
    assert np.nanmedian(cols["swash_angle_2"][phase(11.5, 14)]) > 0.05 and speed[13990] < speed[11010] - 1.0
    assert np.all(np.abs(cols["primary_shaft_speed"][phase(3, 16)] - 160.0) < 15.0)
    assert np.nanmax(cols["high_pressure"]) < 3.5e7
    assert np.all(cols["enable"][phase(0.1, 16)] == 1.0)


def _rig_with(effect: str | None) -> dict:
    """The drive-train file as a rig, with ``effect`` (``<unit>.<effect>``) on in that unit
    beside its bench file's (the diagnosis is not told)."""
    rig = load_yaml("drive_train/train.yaml")
    if effect:
        unit, name = effect.split(".")
        rig[unit] = {**rig[unit], "enabled_effects": [*load_yaml(rig[unit]["bench"])["enabled_effects"], name]}
    return rig


@pytest.mark.slow
@pytest.mark.parametrize("effect", ["secondary.spool_friction", "primary.spool_friction", None])
def test_a_hidden_effect_of_one_unit_is_named_on_that_unit(tmp_path, effect):
    """A lockstep HIL recording over the DBC (12 s of the identification scenario) of a
    rig whose one unit has spool friction the sim lacks: the diagnosis names that effect
    on that unit (the other unit has the same candidate), and the gap shrinks by more than
    90 %; the rig as the bench file reads "no gap". The rig is the project's own model (the
    inverse crime): this checks the per-unit registry and the replay, not the diagnosis
    on a foreign rig. Measured (16 s): secondary 2.104 -> 0.000 %, primary 3.583 -> 0.011 %."""
    from hydraulics_hil.csvio import write_csv
    from hydraulics_sim.diagnosis import diagnose

    columns = run(_rig_with(effect), open_loop_s=12.0, seed=3)
    write_csv(columns, tmp_path / "rig.csv", "drive_train/signals.yaml")
    result = diagnose(tmp_path / "rig.csv", "drive_train/train.yaml", progress=False)
    if effect is None:
        assert result.outcome["verdict"] == "no_gap", result.headline()
        return
    assert result.outcome["named"] == [effect], result.headline()
    assert result.how_far["shrink_pct"] > 90.0, result.how_far


@pytest.mark.slow
def test_the_drive_trains_real_time_hil_loop_over_can_holds_every_rig_cycle(tmp_path):
    """``./hil launch hil-virtual-drive-train --realtime 50``: the drive train's virtual rig
    on its DBC over udp_multicast, the CAN bridge, the controller node with the wheel-torque
    law, the recorder, each its own process in real time (CI runs as root). The bag holds
    every rig cycle from the rest before the start on (rig_cycle), the rig latches no fault,
    and the loop does what the lockstep one does: the secondary motors accelerating, pumps
    braking, the pressure under the relief. Measured (16 s): 16,533 cycles, 29.1-31.4 MPa
    accelerating at -0.275 rad, braking +0.169 rad, at most 33.0 MPa."""
    import subprocess
    import sys
    from pathlib import Path

    from hydraulics_hil.csvio import bag_to_table

    bag = tmp_path / "bag"
    channel = f"239.74.{np.random.default_rng().integers(1, 250)}.{np.random.default_rng().integers(1, 250)}"
    run_ = subprocess.run([sys.executable, "-m", "hydraulics_app.launch", "hil-virtual-drive-train", "--bag", str(bag),
                           "--interface", "udp_multicast", "--channel", channel, "--duration", "16",
                           "--loop-timeout", "0.1", "--realtime", "50"],
                          cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True, timeout=240)
    assert run_.returncode == 0, run_.stdout + run_.stderr
    assert "control starts: 2 readers of the commands, 2 of the sensors after 0.5 s at rest" in run_.stdout, run_.stdout
    assert "safety fault" not in run_.stdout and "faults {}" in run_.stdout, run_.stdout
    columns = bag_to_table(bag, signals="drive_train/signals.yaml")
    cycles = columns["rig_cycle"]
    assert np.all(np.diff(cycles) >= 1) and cycles[-1] - cycles[0] + 1 - cycles.size < 0.01 * cycles.size
    t = columns["time"] - columns["time"][0]
    start = t[np.flatnonzero(columns["applied_enable"] == 1.0)[0]]   # control begins (after the rest)
    phase = lambda a, b: (t >= start + a) & (t < start + b)   # noqa: E731
    assert np.nanmedian(columns["swash_angle_2"][phase(3, 7)]) < -0.1
    assert np.nanmedian(columns["swash_angle_2"][phase(11.5, 14)]) > 0.05
    assert np.nanmax(columns["high_pressure"]) < 3.5e7
