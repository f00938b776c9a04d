"""The servo pump (seed 001) in real time: ``./hil launch espcs`` runs the sim node with the
ESPCS plant, the controller node with the compound pressure control and the recorder,
each its own process over DDS; the chamber pressure reaches every set point of the
scenario, and the recording, diagnosed against the bench file, reads "no gap" for the
sim as configured and names a worn pump the diagnosis was not told of."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SIGNALS = "espcs/signals.yaml"
SETPOINTS = ((3.0, 3.0e6), (6.0, 6.0e6), (9.0, 8.0e6), (12.0, 4.0e6))   # phase ends [s], set points [Pa]


def _launch(tmp_path: Path, plant_config: str = "") -> dict:
    from hydraulics_hil.csvio import bag_to_table, write_csv

    bag = tmp_path / "bag"
    run = subprocess.run([sys.executable, "-m", "hydraulics_app.launch", "espcs", "--bag", str(bag),
                          "--duration", "13", "--plant-config", plant_config],
                         cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "scenario phase 4/4" in run.stdout and "first step: 2 readers" in run.stdout, run.stdout
    columns = bag_to_table(bag, signals=SIGNALS)
    write_csv(columns, tmp_path / "espcs.csv", SIGNALS)
    return columns


@pytest.mark.slow
def test_the_servo_pump_in_real_time_holds_each_set_point_and_reads_no_gap(tmp_path):
    from hydraulics_sim.diagnosis import diagnose

    columns = _launch(tmp_path)
    t = columns["time"] - columns["time"][0]
    assert t[-1] > 12.5 and np.all(np.diff(t) > 0)
    for end, setpoint in SETPOINTS:
        held = (t > end - 0.5) & (t < end - 0.05)
        assert abs(float(np.mean(columns["cylinder_pressure_1"][held])) - setpoint) < 1e4, (end, setpoint)
    result = diagnose(tmp_path / "espcs.csv", "espcs/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "no_gap", result.headline()


@pytest.mark.slow
def test_a_worn_pump_under_closed_loop_control_is_named_from_the_real_time_recording(tmp_path):
    """The rig's pump leaks 60 % more than the bench file's (pump_leakage at 2x its typical
    30 %): the controller still holds the pressures (its integral carries the leak), and
    the diagnosis, replaying the speed the drive was given, names the leak at its size."""
    from hydraulics_sim.diagnosis import diagnose

    raw = yaml.safe_load((ROOT / "config" / "espcs" / "bench.yaml").read_text())
    raw["effects"]["pump_leakage"] = {"pump_leakage_increase": 0.6}
    raw["enabled_effects"] = raw["enabled_effects"] + ["pump_leakage"]
    rig = tmp_path / "rig_bench.yaml"
    rig.write_text(yaml.safe_dump(raw))
    columns = _launch(tmp_path, str(rig))
    t = columns["time"] - columns["time"][0]
    held = (t > 8.5) & (t < 8.95)
    assert abs(float(np.mean(columns["cylinder_pressure_1"][held])) - 8.0e6) < 1e4
    result = diagnose(tmp_path / "espcs.csv", "espcs/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "effect" and result.outcome["named"] == ["pump_leakage"], result.headline()
    scale = next(r for r in result.ranking if r["candidate"] == "pump_leakage")["scale"]
    assert scale == pytest.approx(2.0, rel=0.15), result.ranking[:3]


@pytest.mark.slow
def test_the_servo_pumps_real_time_hil_loop_over_can_reads_no_gap(tmp_path):
    """``./hil launch hil-virtual-espcs --realtime 50``: the servo pump's virtual rig on its
    DBC over udp_multicast, the CAN bridge, the compound controller and the recorder, in
    real time on SCHED_FIFO (CI runs as root). The controller takes no sample until the
    recorder matched ("control starts:"), so the bag begins with the rig at rest and
    disabled (for start_hold_s, 0.5 s), and holds every rig cycle from then on (its
    rig_cycle column). The pressure reaches the scenario's 8 MPa without overshooting by
    more than 2 % (the benchmark's 1 % is on the model; here the round trip over DDS and
    the bus is 2 ms and a host stall holds every process off), and the diagnosis
    against the bench file the rig runs reads "no gap" (the low side moves 30 kPa over the
    DBC's 500 Pa step: its quantisation is counted as noise).

    Measured here (idle host, 14 s): --realtime 50: round trip 2 ms, peak 8.02 MPa,
    held-out gap 0.004 %; without --realtime: round trip 0-55 ms, peak 8.31 MPa; without
    it and one busy process beside: 20-260 ms, peak 13.2 MPa (issue 26's notes)."""
    from hydraulics_hil.csvio import bag_to_table, write_csv
    from hydraulics_sim.diagnosis import diagnose

    bag = tmp_path / "bag"
    channel = f"239.74.{np.random.default_rng().integers(1, 250)}.{np.random.default_rng().integers(1, 250)}"
    run = subprocess.run([sys.executable, "-m", "hydraulics_app.launch", "hil-virtual-espcs", "--bag", str(bag),
                          "--interface", "udp_multicast", "--channel", channel, "--duration", "14",
                          "--loop-timeout", "0.1", "--realtime", "50"],
                         cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "control starts: 2 readers of the commands, 2 of the sensors after 0.5 s at rest" in run.stdout, run.stdout
    columns = bag_to_table(bag, signals=SIGNALS)
    cycles = columns["rig_cycle"]
    assert np.all(np.diff(cycles) >= 1) and cycles[-1] - cycles[0] + 1 - cycles.size < 0.01 * cycles.size
    # the bag begins before the loop: the rig at rest, disabled, its motor still
    rest = slice(0, 400)   # (0.5 s at rest: start_hold_s)
    assert np.all(columns["applied_enable"][rest] == 0.0), columns["applied_enable"][rest]
    assert np.all(np.abs(columns["motor_speed"][rest]) < 1.0), columns["motor_speed"][rest]
    # armed from the start of control to the end of the run (the stop disarms: its last
    # 0.5 s are not judged), and no watchdog latched: a part of the recorder's bag being
    # closed at the loop's own priority starved the loop for ~30 ms, and the bridge
    # latched its command timeout mid-run (then the pump rested, and the checks below
    # passed on the first phase alone)
    enabled = np.flatnonzero(columns["applied_enable"] == 1.0)
    assert enabled.size and np.all(columns["applied_enable"][enabled[0]:-500] == 1.0), \
        np.flatnonzero(columns["applied_enable"][enabled[0]:-500] != 1.0)[:5] + enabled[0]
    assert "safety fault" not in run.stdout and "faults {}" in run.stdout, run.stdout
    assert 7.9e6 < float(np.max(columns["cylinder_pressure_1"])) < 8.16e6
    write_csv(columns, tmp_path / "hil.csv", SIGNALS)
    result = diagnose(tmp_path / "hil.csv", "espcs/bench.yaml", progress=False)
    assert result.outcome["verdict"] == "no_gap", result.headline()
