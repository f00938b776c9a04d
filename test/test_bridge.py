"""The CAN bridge's core (hydraulics_can.bridge.Bridge), without ROS, over python-can's
virtual bus with this test as the rig: a cycle of sensor frames makes one sample; the
bridge arms only on a live rig and sends the command while it is fresh; a command older
than its timeout, the rig's E-stop, a jump of the rig's status counter, a lost bus each
give the safe frame at once and latch; a reset goes to the rig; malformed frames are
counted and change nothing. The gate's clock is the test's (no wall-clock verdict): the
rig's heartbeat timeout is set far above any delay of this host."""
from __future__ import annotations

import time

import can
import pytest

from hydraulics_can.bridge import RESET_S, Bridge
from hydraulics_can.protocol import COMMAND_MESSAGE, HOST_ARM, HOST_IDLE, HOST_RESET, STATE_RUNNING, RigProtocol
from hydraulics_hil.signals import load_signal_table

TIMEOUT_S = 0.1          # the bridge's command timeout on the test's clock
HEARTBEAT_TIMEOUT_S = 60.0   # the rig's heartbeat on the wall clock: never lost by this host's delays here


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def until(predicate, what: str, timeout_s: float = 20.0) -> None:
    """Wait for the bridge's bus thread to have done something (liveness, not a verdict)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"the bridge's bus thread did not {what} within {timeout_s:g} s")
        time.sleep(0.002)


@pytest.fixture
def rig(request):
    """(bridge, rig bus, protocol, clock, samples) on a virtual channel of this test's own."""
    channel = f"bridge_{request.node.name}"
    protocol = RigProtocol("ep_bench/rig.dbc", load_signal_table())
    clock, samples = Clock(), []
    rig_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    bridge = Bridge(protocol, interface="virtual", channel=channel, heartbeat_timeout_s=HEARTBEAT_TIMEOUT_S,
                    cycle_window_s=None, command_timeout_s=TIMEOUT_S, clock=clock,
                    on_sample=lambda stamp, values: samples.append((stamp, values)))
    assert bridge.connect() and not bridge.bus_thread_sends   # (virtual: no file descriptor)
    yield bridge, rig_bus, protocol, clock, samples
    bridge.close()
    rig_bus.shutdown()


def send(bus: can.BusABC, frame) -> None:
    bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))


def received(bus: can.BusABC, protocol: RigProtocol) -> tuple[list[dict], list[int]]:
    """The command frames (decoded) and host heartbeat states the rig has been sent so far."""
    commands, beats = [], []
    command_id = protocol.db.get_message_by_name(COMMAND_MESSAGE).frame_id
    while (message := bus.recv(0.0)) is not None:
        if message.arbitration_id == command_id:
            commands.append(protocol.decode_command(command_id, bytes(message.data), None)[0])
        elif message.arbitration_id == protocol.heartbeat.frame_id:
            beats.append(protocol.decode_heartbeat(message.arbitration_id, bytes(message.data))[0])
    return commands, beats


def a_command(protocol: RigProtocol) -> dict[str, float]:
    """A live command inside every signal's range (enable 1, 6.5 V on the valve)."""
    table = protocol.table
    command = {s.name: 0.5 * (s.minimum + s.maximum) for s in table.of("command")}
    command.update(enable=1.0, valve_voltage=6.5)
    return command


def arm_with_a_running_rig(bridge: Bridge, rig_bus, protocol, clock) -> dict[str, float]:
    assert bridge.rig_refusal() == "rig_heartbeat_lost"    # no status frame yet
    send(rig_bus, protocol.encode_status(1, STATE_RUNNING))
    until(lambda: bridge.link.last_status_time is not None, "read the rig's status frame")
    assert bridge.rig_refusal() is None
    command = a_command(protocol)
    assert bridge.gate.update(list(command), list(command.values()), clock(), 0.0) is None
    assert bridge.arming.request_arm(bridge.rig_refusal()) and bridge.arming.armed
    return command


def test_one_cycle_of_sensor_frames_is_one_sample_with_the_values_sent(rig):
    bridge, rig_bus, protocol, _clock, samples = rig
    table = protocol.table
    values = {n: table.by_name(n).minimum + 0.3 * (table.by_name(n).maximum - table.by_name(n).minimum)
              for n in protocol.sensor_signal_names}
    frames = protocol.encode_sensors(values, 3)
    for frame in frames:
        send(rig_bus, frame)
    until(lambda: samples, "make a sample")
    _stamp, got = samples[0]
    resolution = protocol.resolution()
    for name, value in values.items():   # within one step of the DBC's scaling
        assert got[name] == pytest.approx(value, abs=resolution[name][0]), name
    assert len(samples) == 1 and bridge.link.samples == 1


def test_it_arms_on_a_live_rig_and_sends_the_fresh_command_then_the_safe_state_and_latches(rig):
    bridge, rig_bus, protocol, clock, _samples = rig
    command = arm_with_a_running_rig(bridge, rig_bus, protocol, clock)
    bridge.request_command()
    commands, beats = received(rig_bus, protocol)
    assert len(commands) == 1 and commands[0]["enable"] == 1.0
    assert commands[0]["valve_voltage"] == pytest.approx(command["valve_voltage"], abs=1e-3)
    assert beats == [HOST_ARM]
    # the timeout passes on the gate's clock: the next frame is safe at once, before any latch
    clock.t += 0.5 * TIMEOUT_S
    bridge.tick()
    assert bridge.arming.armed
    clock.t += TIMEOUT_S
    bridge.request_command()
    commands, _ = received(rig_bus, protocol)
    assert commands[-1] == pytest.approx(protocol.table.safe_command(), abs=1e-3)
    # a tick after a stall of this process leaves the commands queued behind it their
    # chance; the tick after that latches
    bridge.tick()
    clock.t += 1e-3
    bridge.tick()
    assert bridge.arming.state == "fault" and bridge.arming.fault_reason == "command_timeout"
    # latched: a fresh command changes nothing until a reset, and the frames stay safe
    assert bridge.gate.update(list(command), list(command.values()), clock(), 0.0) is None
    bridge.request_command()
    commands, beats = received(rig_bus, protocol)
    assert commands and all(c["enable"] == 0.0 for c in commands) and HOST_ARM not in beats
    assert not bridge.arming.request_arm(bridge.rig_refusal())
    level, message, values = bridge.report()
    assert level == "error" and "command_timeout" in message and values["arm_state"] == "fault"
    # the reset is passed on to the rig for RESET_S, then the heartbeat is idle
    bridge.on_reset()
    assert bridge.arming.reset()
    clock.t += bridge.heartbeat_period
    bridge.request_command()
    clock.t += RESET_S + bridge.heartbeat_period
    bridge.request_command()
    _, beats = received(rig_bus, protocol)
    assert beats == [HOST_RESET, HOST_IDLE]


def test_the_rigs_estop_makes_the_next_frame_safe_and_latches(rig):
    bridge, rig_bus, protocol, clock, _samples = rig
    arm_with_a_running_rig(bridge, rig_bus, protocol, clock)
    sent = bridge.sent
    send(rig_bus, protocol.encode_status(2, STATE_RUNNING, estop=True))
    # no command and no tick: the bus thread sends the safe frame once it has read the
    # E-stop (the command is fresh, the bridge armed: the E-stop alone makes it safe)
    until(lambda: bridge.sent > sent, "send a frame on the E-stop")
    commands, _ = received(rig_bus, protocol)
    assert len(commands) == 1 and commands[0]["enable"] == 0.0 and bridge.arming.armed
    bridge.request_command()
    commands, _ = received(rig_bus, protocol)
    assert commands[-1]["enable"] == 0.0
    assert bridge.check_faults() == "rig_estop"
    assert bridge.arming.state == "fault" and bridge.rig_refusal() == "rig_in_fault"


def test_a_heartbeat_loss_latches_though_the_rig_is_back_and_disarmed_before_the_tick(rig):
    """The controller disarmed (its own sensor timeout), then a frame judged the rig lost
    (its status older than the timeout, so it fell silent while armed), then the rig came
    back, all before the tick looked: the tick still latches the loss, and an arm request
    is refused until a reset. (The test's clock stands still: the disarm is within the
    heartbeat timeout of the loss.)"""
    bridge, rig_bus, protocol, clock, _samples = rig
    arm_with_a_running_rig(bridge, rig_bus, protocol, clock)
    last = bridge.link.last_status_time
    bridge.request_command()   # a live frame while armed
    bridge.arming.disarm()   # (before the loss is seen: within the heartbeat timeout of it)
    bridge.wall_clock = lambda: last + 2 * HEARTBEAT_TIMEOUT_S   # the bus time of the next frame
    bridge.request_command()
    commands, _ = received(rig_bus, protocol)
    assert commands[-1]["enable"] == 0.0
    bridge.wall_clock = time.time
    assert bridge.rig_refusal() is None   # the rig is back
    assert bridge.check_faults() == "rig_heartbeat_lost" and bridge.arming.state == "fault"
    assert not bridge.arming.request_arm(bridge.rig_refusal())


def test_a_jump_of_the_rigs_status_counter_latches(rig):
    bridge, rig_bus, protocol, clock, _samples = rig
    arm_with_a_running_rig(bridge, rig_bus, protocol, clock)
    send(rig_bus, protocol.encode_status(5, STATE_RUNNING))   # after 1: three status frames lost or forged
    until(lambda: bridge.link.last_status_counter == 5, "read the second status frame")
    assert bridge.check_faults() == "status_counter_jump" and bridge.arming.state == "fault"


def test_malformed_frames_are_counted_and_change_nothing(rig):
    bridge, rig_bus, protocol, clock, samples = rig
    arm_with_a_running_rig(bridge, rig_bus, protocol, clock)
    status_id = protocol.status.frame_id
    sensor_id = protocol.db.get_message_by_name("RIG_SENSORS_1").frame_id
    for _ in range(5):
        rig_bus.send(can.Message(arbitration_id=status_id, data=bytes(2), is_extended_id=False))   # DLC 2
        rig_bus.send(can.Message(arbitration_id=sensor_id, data=bytes(8), is_extended_id=False))   # checksum 0
    send(rig_bus, protocol.encode_status(2, STATE_RUNNING))
    until(lambda: bridge.link.last_status_counter == 2, "read the good status frame after them")
    assert sum(bridge.link.rejected.values()) == 10 and bridge.link.rejected["wrong_dlc"] == 5
    assert bridge.check_faults() is None and bridge.arming.armed
    assert bridge.bus is not None and bridge.bus_errors == 0 and not samples
    bridge.request_command()
    commands, _ = received(rig_bus, protocol)
    assert commands[-1]["enable"] == 1.0


def test_a_bus_error_latches_bus_down_and_the_bus_reopens_after_the_backoff(rig):
    bridge, rig_bus, protocol, clock, _samples = rig
    arm_with_a_running_rig(bridge, rig_bus, protocol, clock)

    def broken(timeout=None):
        raise can.CanOperationError("bus-off (injected)")

    bridge.bus.recv = broken
    until(lambda: bridge.reader_error is not None, "stop on the bus error")
    bridge.tick()
    assert bridge.bus is None and bridge.bus_errors == 1 and bridge.reconnects == 1
    assert bridge.arming.state == "fault" and bridge.arming.fault_reason == "bus_down"
    assert bridge.report()[0] == "error"
    bridge.tick()   # within the backoff: still down
    assert bridge.bus is None
    clock.t += bridge.backoff
    bridge.tick()
    assert bridge.bus is not None and bridge.reader_error is None
    send(rig_bus, protocol.encode_status(2, STATE_RUNNING))
    until(lambda: bridge.link.last_status_counter == 2, "read frames on the reopened bus")
    _level, _message, values = bridge.report()
    assert values["bus_open"] and values["rig_alive"] and values["reconnects"] == 1
