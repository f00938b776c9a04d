"""Open-loop commands for any plant (hydraulics_ctrl.open_loop and its node), and the
fixed pump line run as a rig would be: the sim node in real time, commanded by the
open-loop node, recorded by the recorder, converted by bag_to_csv and diagnosed
against its bench file (issue 24: the second plant through the whole chain; issue 25:
a real-time recording of the sim diagnosed against its own bench file reads no gap,
and one with an effect the diagnosis is not told of names it)."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml

from hydraulics_ctrl.open_loop import OpenLoopCommands
from hydraulics_hil.signals import load_signal_table

from nodes import ROOT

FPL_SIGNALS = "fixed_pump_line/signals.yaml"


def test_open_loop_commands_are_whole_in_range_and_safe_after_the_end():
    table = load_signal_table(FPL_SIGNALS)
    commands = OpenLoopCommands.for_plant("fixed_pump_line", table, 2.0, 1e-3, seed=3)
    assert commands.names == table.names("command")
    rows = np.array([commands.at(k * 1e-3) for k in range(2000)])
    for j, name in enumerate(commands.names):
        signal = table.by_name(name)
        assert np.all((rows[:, j] >= signal.minimum) & (rows[:, j] <= signal.maximum)), name
    assert rows[:, commands.names.index("enable")].max() == 1.0   # it runs the plant
    safe = table.safe_command()
    assert dict(zip(commands.names, commands.at(2.0))) == safe
    assert dict(zip(commands.names, commands.at(-0.001))) == safe


def test_open_loop_refuses_a_partial_or_out_of_range_scenario():
    table = load_signal_table(FPL_SIGNALS)
    names = ("drive_speed_setpoint", "load_valve_opening", "enable")
    with pytest.raises(ValueError, match="missing.*enable"):
        OpenLoopCommands(table, names[:2], np.ones((10, 2)), 1e-3)
    with pytest.raises(ValueError, match="unknown.*valve_voltage"):
        OpenLoopCommands(table, (*names, "valve_voltage"), np.ones((10, 4)), 1e-3)
    bad = np.tile([100.0, 0.5, 1.0], (10, 1))
    bad[4, 0] = 500.0   # rad/s, above the table's 320
    with pytest.raises(ValueError, match="drive_speed_setpoint = 500 rad/s at row 4"):
        OpenLoopCommands(table, names, bad, 1e-3)
    bad[4, 0] = np.nan
    with pytest.raises(ValueError, match="row 4"):
        OpenLoopCommands(table, names, bad, 1e-3)


def _run_and_diagnose(tmp_path, plant_config: str = "") -> tuple[dict, object]:
    """``./hil launch fixed-pump`` for 16 s (the scenario's 14 s and the end), then
    bag_to_csv and the diagnosis against the shipped bench file."""
    from hydraulics_hil.csvio import bag_to_table, write_csv
    from hydraulics_sim.diagnosis import diagnose

    bag = tmp_path / "bag"
    run = subprocess.run([sys.executable, "-m", "hydraulics_app.launch", "fixed-pump", "--bag", str(bag),
                          "--duration", "16", "--plant-config", plant_config],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "scenario finished after 14.0 s" in run.stdout, run.stdout
    columns = bag_to_table(bag, signals=FPL_SIGNALS)
    write_csv(columns, tmp_path / "line.csv", FPL_SIGNALS)
    return columns, diagnose(tmp_path / "line.csv", "fixed_pump_line/bench.yaml", progress=False)


@pytest.mark.slow
def test_a_real_time_recording_of_the_line_diagnosed_against_its_own_bench_file_reads_no_gap(tmp_path):
    columns, result = _run_and_diagnose(tmp_path)
    t = columns["time"]
    assert t[-1] - t[0] > 14.0 and np.all(np.diff(t) > 0), (t[0], t[-1])
    assert result.outcome["verdict"] == "no_gap", result.headline()


@pytest.mark.slow
def test_a_real_time_recording_with_pump_leakage_the_diagnosis_was_not_told_of_names_it(tmp_path):
    """The sim as a rig whose pump leaks 1.6x the bench file's typical coefficient
    (3.2e-12 m^3/(s Pa): 7 % of full flow at 250 bar)."""
    raw = yaml.safe_load((ROOT / "config" / "fixed_pump_line" / "bench.yaml").read_text())
    raw["effects"]["pump_leakage"] = {"pump_leakage_coefficient": 3.2e-12}
    raw["enabled_effects"] = ["pump_leakage"]
    rig = tmp_path / "rig_bench.yaml"
    rig.write_text(yaml.safe_dump(raw))
    _columns, result = _run_and_diagnose(tmp_path, str(rig))
    assert result.outcome["verdict"] == "effect" and result.outcome["named"] == ["pump_leakage"], result.headline()
    scale = next(r for r in result.ranking if r["candidate"] == "pump_leakage")["scale"]
    assert scale == pytest.approx(1.6, rel=0.15), result.ranking[:3]
