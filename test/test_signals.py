import math

import pytest

from hydraulics_hil.commands import CommandGate
from hydraulics_hil.paths import ConfigError
from hydraulics_hil.signals import load_signal_table


def test_table_has_both_directions_and_safe_commands():
    table = load_signal_table()
    assert "pump_pressure" in table.names("sensor")
    assert "valve_voltage" in table.names("command")
    for signal in table.of("command"):
        assert signal.minimum <= signal.safe <= signal.maximum
    assert table.by_name("pump_pressure").unit == "Pa"
    assert set(table.topics) >= {"sensors", "command"}


def test_malformed_table_names_the_file(tmp_path):
    bad = tmp_path / "signals.yaml"
    bad.write_text("topics: {sensors: /s, command: /c}\nsignals:\n"
                   "  - {name: x, direction: command, unit: V, min: 0, max: 1}\n")
    with pytest.raises(ConfigError, match=r"signals.yaml.*'safe'"):
        load_signal_table(str(bad))
    bad.write_text("signals: []\n")
    with pytest.raises(ConfigError, match="topics"):
        load_signal_table(str(bad))
    with pytest.raises(ConfigError, match="not found"):
        load_signal_table(str(tmp_path / "missing.yaml"))


def test_gate_rejects_bad_commands_and_keeps_the_last_good_one():
    table = load_signal_table()
    gate = CommandGate(table, timeout_s=0.1)
    safe = gate.current(0.0).copy()
    assert gate.value(safe, "enable") == 0.0  # no command yet: safe state
    assert gate.update(["valve_voltage", "enable"], [12.0, 1.0], now=1.0) is None
    good = gate.current(1.05).copy()
    assert gate.value(good, "valve_voltage") == 12.0
    assert gate.update(["valve_voltage"], [math.nan], now=1.06) == "not_finite"
    assert gate.update(["valve_voltage"], [1e6], now=1.06) == "out_of_range"
    assert gate.update(["no_such_signal"], [1.0], now=1.06) == "unknown_signal"
    assert gate.update(["valve_voltage", "enable"], [5.0], now=1.06) == "length_mismatch"
    # a bad value rejects the whole message: enable must not change either
    assert gate.update(["enable", "valve_voltage"], [0.0, math.inf], now=1.06) == "not_finite"
    assert gate.value(gate.current(1.07), "valve_voltage") == 12.0
    assert gate.value(gate.current(1.07), "enable") == 1.0
    assert sum(gate.rejected.values()) == 5
    # stale after the timeout (measured from the last *good* command)
    assert gate.is_stale(1.11)
    assert list(gate.current(1.11)) == list(safe)
    assert gate.stale_events == 2  # once at start, once now


def test_gate_rejects_a_command_older_than_its_timeout_by_its_stamp():
    """A command held back in a queue (older than the timeout by its stamp) is not applied."""
    table = load_signal_table()
    gate = CommandGate(table, timeout_s=0.02)
    assert gate.update(["valve_voltage", "enable"], [12.0, 1.0], now=1.0, age_s=0.001) is None
    assert gate.update(["valve_voltage", "enable"], [3.0, 1.0], now=1.001, age_s=0.17) == "stale"
    assert gate.rejected["stale"] == 1
    assert gate.value(gate.current(1.002), "valve_voltage") == 12.0  # the old decision did not land
    assert gate.update(["valve_voltage", "enable"], [3.0, 1.0], now=1.003, age_s=None) is None  # age unknown
    assert gate.value(gate.current(1.004), "valve_voltage") == 3.0


def test_gate_refuses_a_timeout_that_is_not_a_number():
    """NaN compares false with every age: such a gate would never go stale."""
    with pytest.raises(ValueError, match="finite"):
        CommandGate(load_signal_table(), timeout_s=math.nan)
