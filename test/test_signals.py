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


def whole(**values: float) -> tuple[list[str], list[float]]:
    """A whole command message: the safe command with ``values`` in place."""
    command = {**load_signal_table().safe_command(), **values}
    return list(command), list(command.values())


def test_gate_takes_a_command_whole_or_refuses_it():
    """Every command signal once, finite, in range, or the message is refused and counted;
    no signal keeps a value from an earlier message."""
    gate = CommandGate(load_signal_table(), timeout_s=0.1)
    safe = gate.current(0.0).copy()
    assert gate.value(safe, "enable") == 0.0  # no command yet: safe state
    assert gate.is_stale(0.0)
    assert gate.update(*whole(valve_voltage=12.0, enable=1.0), now=1.0) is None
    good = gate.current(1.05).copy()
    assert gate.value(good, "valve_voltage") == 12.0 and gate.value(good, "enable") == 1.0
    names, values = whole(valve_voltage=12.0, enable=1.0)
    cases = {
        "missing_signal": (["valve_voltage"], [24.0]),
        "empty": None,
        "not_finite": (names, [math.nan if n == "valve_voltage" else v for n, v in zip(names, values)]),
        "out_of_range": (names, [1e6 if n == "valve_voltage" else v for n, v in zip(names, values)]),
        "unknown_signal": (names[:-1] + ["no_such_signal"], values),
        "duplicate_signal": (names[:-1] + [names[0]], values),
        "length_mismatch": (names, values[:-1]),
    }
    for reason, message in cases.items():
        expected = "missing_signal" if reason == "empty" else reason
        assert gate.update(*(message or ([], [])), now=1.06) == expected, reason
    # a bad value rejects the whole message: nothing changed, the refusals counted by reason
    assert list(gate.current(1.07)) == list(good)
    assert gate.rejected == {"missing_signal": 2, "not_finite": 1, "out_of_range": 1, "unknown_signal": 1,
                             "duplicate_signal": 1, "length_mismatch": 1}
    # refused messages do not refresh the timeout: stale 0.1 s after the last good one
    assert not gate.is_stale(1.099) and gate.is_stale(1.101)
    assert list(gate.current(1.11)) == list(safe)
    # the order of the names does not matter; every value is the new message's
    assert gate.update(list(reversed(names)), list(reversed(values)), now=1.2) is None
    assert list(gate.current(1.2)) == list(good)


def test_a_partial_or_empty_command_never_revives_a_dead_controllers_command():
    """The issue's reproduction: a dead controller's whole command at t = 0, then an empty
    message at 0.5 s (it used to refresh the timeout) and {valve_voltage: 24} alone at 1 s
    (it used to re-apply enable = 1): both refused, the gate stale, the safe state applied."""
    gate = CommandGate(load_signal_table(), timeout_s=0.1)
    assert gate.update(*whole(valve_voltage=13.5, enable=1.0, load_valve_opening=0.4), now=0.0) is None
    assert gate.update([], [], now=0.5) == "missing_signal"
    assert gate.is_stale(0.55)
    assert gate.update(["valve_voltage"], [24.0], now=1.0) == "missing_signal"
    assert gate.value(gate.current(1.0), "enable") == 0.0 and gate.value(gate.current(1.0), "valve_voltage") == 0.0
    # and a disarmed node applies the safe state whatever the gate holds
    assert gate.update(*whole(valve_voltage=13.5, enable=1.0), now=1.0) is None
    assert list(gate.current(1.0, armed=False)) == list(gate.safe)


def test_gate_rejects_a_command_older_than_its_timeout_by_its_stamp():
    """A command held back in a queue (older than the timeout by its stamp) is not applied;
    one stamped further ahead than the timeout (a sender's clock that is off) neither."""
    gate = CommandGate(load_signal_table(), timeout_s=0.02)
    assert gate.update(*whole(valve_voltage=12.0, enable=1.0), now=1.0, age_s=0.001) is None
    assert gate.update(*whole(valve_voltage=3.0, enable=1.0), now=1.001, age_s=0.17) == "stale"
    assert gate.update(*whole(valve_voltage=3.0, enable=1.0), now=1.001, age_s=-0.5) == "stamp_in_future"
    assert gate.update(*whole(valve_voltage=3.0, enable=1.0), now=1.001, age_s=math.nan) == "stale"
    assert gate.rejected["stale"] == 2
    assert gate.value(gate.current(1.002), "valve_voltage") == 12.0  # the old decision did not land
    assert gate.update(*whole(valve_voltage=3.0, enable=1.0), now=1.003, age_s=None) is None  # lockstep
    assert gate.value(gate.current(1.004), "valve_voltage") == 3.0


def test_a_late_command_is_stale_at_its_stamp_plus_the_timeout_not_later():
    """A command delivered 15 ms after its stamp drives the rig until 20 ms after it was
    made, not 20 ms after it arrived; a stamp ahead of the receiver's clock lengthens nothing."""
    gate = CommandGate(load_signal_table(), timeout_s=0.02)
    assert gate.update(*whole(valve_voltage=12.0, enable=1.0), now=1.0, age_s=0.015) is None
    assert not gate.is_stale(1.004)          # made at 0.985: fresh until 1.005
    assert gate.is_stale(1.0051)
    assert list(gate.current(1.0051)) == list(gate.safe)
    assert gate.update(*whole(valve_voltage=12.0, enable=1.0), now=2.0, age_s=-0.01) is None
    assert not gate.is_stale(2.0199) and gate.is_stale(2.0201)   # from its arrival, as without a stamp


def test_arming_latches_every_fault_until_a_reset():
    from hydraulics_hil.commands import Arming, unauthorised_publishers

    arming = Arming()
    assert not arming.armed
    assert not arming.request_arm("no_valid_command") and arming.refused["no_valid_command"] == 1
    assert arming.request_arm(None) and arming.armed
    arming.disarm()                      # orderly: no latch
    assert arming.state == "disarmed" and arming.request_arm(None)
    assert arming.fault("command_timeout") and not arming.fault("command_timeout")   # latched once
    assert not arming.request_arm(None) and arming.refused["latched_fault"] == 1
    arming.disarm()
    assert arming.state == "fault"       # a disarm request does not clear a fault
    assert arming.reset() and arming.state == "disarmed" and not arming.reset()
    assert arming.request_arm(None) and arming.arms == 3
    assert arming.summary()["faults_command_timeout"] == 1
    assert unauthorised_publishers([("/", "hydraulics_controller"), ("/", "talker"), ("/ns", "hydraulics_controller")],
                                   "/hydraulics_controller") == ["/ns/hydraulics_controller", "/talker"]


def test_gate_refuses_a_timeout_that_is_not_a_number():
    """NaN compares false with every age: such a gate would never go stale."""
    with pytest.raises(ValueError, match="finite"):
        CommandGate(load_signal_table(), timeout_s=math.nan)


class _FakeNode:
    """The few calls :class:`CommandGuard` makes on a node, with a graph and a DDS match
    count the test sets: the guard's rules without a running ROS graph."""

    class _Subscription:
        def __init__(self) -> None:
            self.writers = 0

        def get_publisher_count(self) -> int:
            return self.writers

    class _Logger:
        def __init__(self) -> None:
            self.errors: list[str] = []

        def error(self, text: str, **_) -> None:
            self.errors.append(text)

        def info(self, text: str, **_) -> None:
            pass

    class _Clock:
        def __init__(self) -> None:
            self.ns = 10**18

        def now(self):
            return type("Now", (), {"nanoseconds": self.ns})()

    def __init__(self) -> None:
        self.graph: list[tuple[str, str]] = []   # (namespace, node name) of the command topic's writers
        self.command_subscription = self._Subscription()
        self.logger, self.clock = self._Logger(), self._Clock()

    def create_subscription(self, _type, topic, _callback, _qos, event_callbacks=None):
        return self.command_subscription if event_callbacks is not None else self._Subscription()

    def create_timer(self, *_):
        return None

    def get_publishers_info_by_topic(self, topic):
        return [type("Info", (), {"node_namespace": ns, "node_name": name})()
                for ns, name in self.graph] if topic == "/hydraulics/command" else []

    def get_logger(self):
        return self.logger

    def get_clock(self):
        return self.clock


def _command_message(stamp_ns: int, **values):
    names, position = whole(**values)
    stamp = type("Stamp", (), {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9})()
    return type("Msg", (), {"name": names, "position": position, "header": type("H", (), {"stamp": stamp})()})()


def _armed_guard():
    from hydraulics_hil.commands import Arming
    from hydraulics_hil.ros import LATEST_QOS, CommandGuard

    node, now = _FakeNode(), [100.0]
    gate, arming = CommandGate(load_signal_table(), timeout_s=0.02), Arming()
    guard = CommandGuard(node, load_signal_table(), gate, arming, "/hydraulics_controller", lambda: None,
                         lambda: now[0])
    guard.subscribe_commands(lambda msg: None, LATEST_QOS)
    node.graph = [("/", "hydraulics_controller")]
    node.command_subscription.writers = 1
    assert guard.on_command(_command_message(node.clock.ns, valve_voltage=3.0, enable=1.0)) is None
    guard.on_arm(type("Arm", (), {"data": "arm"})())
    assert arming.armed
    return node, guard, gate, arming


def test_a_second_writers_command_is_refused_before_its_matched_event_or_the_graph():
    """The executor may take a stray's first command before DDS's matched event and before
    the graph lists its node: the match count, read at each message, refuses it and latches
    the safe state; the gate keeps the controller's command (by its stamp)."""
    node, guard, gate, arming = _armed_guard()
    controller_stamp = node.clock.ns
    node.command_subscription.writers = 2              # DDS matched the stray's writer; no event yet
    node.clock.ns += 1_000_000
    reason = guard.on_command(_command_message(node.clock.ns, valve_voltage=24.0, enable=1.0))
    assert reason == "unauthorised_publisher"
    assert arming.state == "fault" and arming.fault_reason == "unauthorised_publisher"
    assert guard.summary()["accepted_command_stamp_ns"] == controller_stamp
    assert gate.value(gate.values, "valve_voltage") == 3.0
    # the graph names it later; the controller's own commands are refused while it is there
    node.graph.append(("/", "stray"))
    guard.check_graph()
    assert guard.intruders == ["/stray"] and "/stray" in guard.summary()["other_publishers_since_reset"]
    assert guard.on_command(_command_message(node.clock.ns, valve_voltage=3.0, enable=1.0)) == "unauthorised_publisher"
    # gone from DDS and the graph: commands are taken again, the latch holds until a reset
    node.graph.pop()
    node.command_subscription.writers = 1
    assert guard.on_command(_command_message(node.clock.ns, valve_voltage=3.0, enable=1.0)) is None
    assert arming.state == "fault"


def test_a_new_writer_while_armed_latches_though_the_count_did_not_rise():
    """The controller's writer goes as a stray's comes: the count stays 1 and the graph still
    lists the controller, but DDS's matched event says a writer was added while armed."""
    node, guard, _gate, arming = _armed_guard()
    status = type("Matched", (), {"current_count": 1, "current_count_change": 1})()
    guard.on_matched(status)
    assert arming.state == "fault" and arming.fault_reason == "unauthorised_publisher"


def test_a_throttled_log_line_is_judged_by_key_and_period_before_rclpy_is_called():
    from hydraulics_hil.ros import Throttle

    now = [0.0]
    throttle = Throttle(1.0, clock=lambda: now[0])
    assert throttle("refused") and not throttle("refused")     # the first, then held back
    assert throttle("stale")                                     # another key: its own period
    now[0] = 0.999
    assert not throttle("refused")
    now[0] = 1.0
    assert throttle("refused") and not throttle("refused")
