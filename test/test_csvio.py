"""The recording CSV: what write_csv writes reads back exactly, and a file that is not
such a recording gets one line naming the file and what is wrong, with exit status 2,
from every command that reads it (no traceback, nothing written)."""
from __future__ import annotations

import numpy as np
import pytest

from hydraulics_hil.csvio import CsvError, main as bag_to_csv, main_to_bag as csv_to_bag, read_csv, write_csv
from hydraulics_sim.replay import main as replay

HEADER = "time [s],pump_pressure [Pa],valve_voltage [V]\n"
BAD = {
    "empty": ("", "empty"),
    "header only": (HEADER, "a header and no rows"),
    "not text": (b"\xde\xad\xbe\xef\x00\xff", "not a CSV text file"),
    "unknown column": ("time_s,pump_pressure [Pa]\n0,1\n", "column 'time_s' is not a signal"),
    "not SI": ("time [s],pump_pressure [bar]\n0,1\n", "is in 'bar', expected 'Pa'"),
    "repeated column": ("time [s],pump_pressure [Pa],pump_pressure [Pa]\n0,1,1\n", "appears twice"),
    "no time": ("pump_pressure [Pa]\n1\n", "no 'time [s]' column"),
    "short row": (HEADER + "0,1,2\n0.001,1\n", "line 3 has 2 cells, the header 3"),
    "text cell": (HEADER + "0,1,2\n0.001,1,2\n0.002,1e5,open\n", "line 4, column 'valve_voltage': 'open' is not a number"),
    "time missing": (HEADER + "0,1,2\n,1,2\n", "time column has empty or non-finite cells"),
}


def write(path, content):
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def test_write_then_read_is_exact_and_empty_cells_are_missing_samples(tmp_path):
    rng = np.random.default_rng(3)
    columns = {"time": np.arange(50) * 1e-3, "pump_pressure": rng.uniform(0, 3e7, 50),
               "valve_voltage": rng.normal(0, 5, 50)}
    columns["pump_pressure"][7] = np.nan
    write_csv(columns, tmp_path / "a.csv")
    again = read_csv(tmp_path / "a.csv")
    assert again.keys() == columns.keys()
    for name in columns:
        np.testing.assert_array_equal(again[name], columns[name])   # repr() of a double reads back to itself
    gap = read_csv(write(tmp_path / "gap.csv", HEADER + "0,1,2\n0.001,,2\n"))
    assert np.isnan(gap["pump_pressure"][1]) and gap["valve_voltage"][1] == 2.0



def test_a_column_the_signal_table_lacks_leaves_an_existing_file_as_it_was(tmp_path):
    out = write(tmp_path / "kept.csv", HEADER + "0,1,2\n")
    with pytest.raises(KeyError, match="ls_pressure"):
        write_csv({"time": np.zeros(2), "ls_pressure": np.ones(2)}, out)   # not an EP bench signal
    assert out.read_text(encoding="utf-8") == HEADER + "0,1,2\n"

@pytest.mark.parametrize("case", sorted(BAD))
def test_a_file_that_is_not_a_recording_is_named_with_its_fault(tmp_path, case):
    content, message = BAD[case]
    path = write(tmp_path / "rec.csv", content)
    with pytest.raises(CsvError, match="rec.csv") as error:
        read_csv(path)
    assert message in str(error.value)


@pytest.mark.parametrize("case", ["empty", "not text", "text cell", "short row"])
def test_the_commands_answer_a_bad_file_with_one_line_and_status_2(tmp_path, capsys, case):
    path = write(tmp_path / "rec.csv", BAD[case][0])
    for name, command in (("replay", lambda: replay([str(path), str(tmp_path / "out.csv")])),
                          ("csv_to_bag", lambda: csv_to_bag([str(path), str(tmp_path / "bag")])),
                          ("bag_to_csv", lambda: bag_to_csv([str(path), str(tmp_path / "out.csv")]))):
        assert command() == 2, name
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"{name}: ") and "\n" not in err and "rec.csv" in err, (name, err)
        assert "Traceback" not in err
        assert not (tmp_path / "out.csv").exists() and not (tmp_path / "bag").exists(), name


def test_the_recording_commands_refuse_before_they_run(tmp_path, capsys):
    """A missing output directory was found only after the whole lockstep run (then lost)."""
    from hydraulics_can.lockstep_hil import main as lockstep_hil
    from hydraulics_app.rig_recordings import main as rig_recordings
    assert lockstep_hil([str(tmp_path / "no" / "such" / "dir" / "rig.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lockstep_hil: ") and "does not exist" in err, err
    bad = write(tmp_path / "scenario.yaml", "phases:\n  - {duration_s: 1.0, pressure_setpont: 1.0e7}\n")
    assert lockstep_hil([str(tmp_path / "rig.csv"), "--scenario", str(bad)]) == 2
    assert "unknown value 'pressure_setpont'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        rig_recordings([str(tmp_path / "out"), "--cases", "0"])
    assert stop.value.code == 2 and not (tmp_path / "out").exists()
    from hydraulics_sim.diagnosis.cli import main as diagnose
    blocker = write(tmp_path / "a_file", "")
    assert diagnose([str(tmp_path / "rig.csv"), "--out", str(blocker / "report")]) == 2
    assert "is not a directory" in capsys.readouterr().err


def damaged_bag(tmp_path):
    """A 2 s recording (1 kHz) as a bag, then two messages damaged in the file's bytes: the
    pump pressure of sample 700 set to 1e30 Pa (a flipped exponent), and the length of a
    signal name in sample 1300 set to 2**31 (the decoder cannot read the message). The
    file's checksums are then computed again (as if the bytes had been damaged before
    they were written, where no checksum can see it): the message checks must catch it."""
    import struct

    from hydraulics_hil.csvio import table_to_bag
    from hydraulics_hil.signals import load_signal_table

    table = load_signal_table()
    n = 2000
    columns = {"time": np.arange(n) * 1e-3}
    for s in table.signals:
        columns[s.name] = np.full(n, 0.5 * (s.minimum + s.maximum))
    columns["pump_pressure"] = 1.0e7 + np.arange(n) * 13.0   # each sample's pressure unique in the file
    columns["pump_pressure"][1300] = 7.77e6
    table_to_bag(columns, tmp_path / "rig")
    mcap = next((tmp_path / "rig").glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    at = data.find(struct.pack("<d", columns["pump_pressure"][700]))
    assert at > 0 and data.count(struct.pack("<d", columns["pump_pressure"][700])) == 1
    data[at:at + 8] = struct.pack("<d", 1e30)
    at = data.find(struct.pack("<d", 7.77e6))
    name = data.rfind(b"pump_pressure\x00", 0, at)   # the name before it, in the same message
    data[name - 4:name] = struct.pack("<I", 2 ** 31)
    mcap.write_bytes(bytes(data))
    from hydraulics_hil import mcapcheck
    mcapcheck.seal(mcap)
    return tmp_path / "rig", columns


def test_a_damaged_bag_is_never_read_as_silent_values(tmp_path, capsys):
    """Bytes damaged inside two messages: a plain read refuses the bag naming the first and
    where it is; bag_to_csv --partial leaves both out (each sample's other values intact),
    says so on stderr with the holes they leave, and exits 0; without it, exit 2 and one
    line; diagnose and replay say the same, without a traceback."""
    from hydraulics_hil.bag import BagError
    from hydraulics_hil.csvio import bag_to_table

    bag, columns = damaged_bag(tmp_path)
    with pytest.raises(BagError, match=r"a damaged message on /hydraulics/sensors recorded at 0\.700000 s: "
                                       r"pump_pressure = 1e\+30 Pa is outside"):
        bag_to_table(bag)
    damaged: list = []
    back = bag_to_table(bag, partial=True, damaged=damaged)
    assert [round(t, 3) for t, _topic, _why in damaged] == [0.7, 1.3], damaged
    assert "does not decode" in damaged[1][2]
    assert back["time"].size == columns["time"].size - 2
    keep = np.ones(columns["time"].size, bool)
    keep[[700, 1300]] = False
    assert np.array_equal(back["pump_pressure"], columns["pump_pressure"][keep])
    assert bag_to_csv([str(bag), str(tmp_path / "x.csv")]) == 2
    assert "damaged message" in capsys.readouterr().err and not (tmp_path / "x.csv").exists()
    assert bag_to_csv([str(bag), str(tmp_path / "y.csv"), "--partial"]) == 0
    err = capsys.readouterr().err
    assert "2 damaged messages left out" in err and "2 holes in the sample times, 0.002 s missing" in err, err
    from hydraulics_sim.diagnosis.cli import main as diagnose
    assert diagnose([str(bag), "--out", str(tmp_path / "report"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--partial" in err and "Traceback" not in err
    assert replay([str(bag), str(tmp_path / "sim.csv")]) == 2
    assert "damaged message" in capsys.readouterr().err


def test_a_plants_own_signal_table_gives_its_own_columns(tmp_path):
    """A recording of the fixed pump line in its own signal table (config/fixed_pump_line/):
    csv_to_bag and bag_to_csv with --signals carry exactly its four sensors and three
    commands, value for value; read with the EP bench's table, the sensors it lacks are
    missing samples (NaN), not values; and a column of the other table is refused."""
    from hydraulics_hil.signals import load_signal_table

    signals = "fixed_pump_line/signals.yaml"
    table = load_signal_table(signals)
    rng = np.random.default_rng(5)
    n = 300
    columns = {"time": np.arange(n) * 1e-3}
    for s in table.signals:
        columns[s.name] = rng.uniform(s.minimum, s.maximum, n)
    write_csv(columns, tmp_path / "line.csv", signals)
    assert csv_to_bag([str(tmp_path / "line.csv"), str(tmp_path / "bag"), "--signals", signals]) == 0
    assert bag_to_csv([str(tmp_path / "bag"), str(tmp_path / "back.csv"), "--signals", signals]) == 0
    back = read_csv(tmp_path / "back.csv", signals)
    assert set(back) == {"time", "pump_pressure", "drive_speed", "pump_flow", "load_flow",
                         "drive_speed_setpoint", "load_valve_opening", "enable",
                         # (its table's echo of the applied command)
                         "applied_drive_speed_setpoint", "applied_load_valve_opening", "applied_enable"}
    for name in ("pump_pressure", "drive_speed", "pump_flow", "load_flow"):
        np.testing.assert_array_equal(back[name], columns[name])
    np.testing.assert_allclose(back["time"], columns["time"], atol=1e-9)
    from hydraulics_hil.csvio import bag_to_table
    as_ep = bag_to_table(tmp_path / "bag")
    assert np.all(np.isnan(as_ep["swash_angle"])) and np.array_equal(as_ep["pump_pressure"], columns["pump_pressure"])
    write(tmp_path / "ep.csv", "time [s],swash_angle [rad]\n0,0.1\n")
    with pytest.raises(CsvError, match="swash_angle.*fixed_pump_line/signals.yaml"):
        read_csv(tmp_path / "ep.csv", signals)


def test_a_bag_of_another_plant_is_read_with_that_plants_table(tmp_path, capsys):
    """bag_to_csv without --signals on a servo pump's bag: the EP bench's table does not
    name its signals; the one plant table that does is taken, and it says so; with the EP
    bench's table asked for by name, the bag is refused (exit 2), nothing written."""
    from hydraulics_hil.csvio import table_to_bag
    from hydraulics_hil.signals import load_signal_table

    n = 50
    table = load_signal_table("espcs/signals.yaml")
    columns = {"time": np.arange(n) * 1e-3}
    for signal in table.signals:
        if signal.name != "rig_cycle":
            columns[signal.name] = np.full(n, 0.5 * (signal.minimum + signal.maximum))
    bag = tmp_path / "espcs_bag"
    table_to_bag(columns, bag, signals="espcs/signals.yaml")
    assert bag_to_csv([str(bag), str(tmp_path / "a.csv")]) == 0
    assert "espcs/signals.yaml's (not the EP bench's)" in capsys.readouterr().err
    back = read_csv(tmp_path / "a.csv", signals="espcs/signals.yaml")
    assert np.array_equal(back["cylinder_pressure_1"], columns["cylinder_pressure_1"])
    assert bag_to_csv([str(bag), str(tmp_path / "b.csv"), "--signals", "ep_bench/signals.yaml"]) == 2
    assert not (tmp_path / "b.csv").exists()
