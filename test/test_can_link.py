"""Host link and virtual rig over python-can's virtual bus (one process): the loop
closes through the DBC protocol, the rig arms only on the host's request and
latches every fault until a reset, the host never sends commands when the rig's
heartbeat is lost, bad frames are counted and never fatal."""
from __future__ import annotations

import math

import can
import numpy as np
import pytest

from hydraulics_can.link import RigLink
from hydraulics_can.protocol import HOST_ARM, HOST_IDLE, HOST_RESET, STATE_FAULT, STATE_READY, STATE_RUNNING, RigProtocol
from hydraulics_can.virtual_rig import VirtualRig
from hydraulics_ctrl.angle import EPModel, ModelBasedAngleController
from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants import make_plant

PERIOD = 1e-3


@pytest.fixture
def buses(request):
    channel = f"test_{request.node.name}"
    rig_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    host_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    third = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    yield rig_bus, host_bus, third
    for bus in (rig_bus, host_bus, third):
        bus.shutdown()


def send(bus, frame) -> None:
    bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))


def drain(bus, link):
    samples = []
    while (message := bus.recv(0.0)) is not None:
        out = link.on_message(message)
        if out:
            samples.append(out)
    return samples


@pytest.mark.slow
def test_loop_closes_through_the_protocol_and_matches_the_direct_plant(buses):
    rig_bus, host_bus, _ = buses
    protocol = RigProtocol()
    bench = load_yaml("ep_bench/bench.yaml")
    rig = VirtualRig(rig_bus, make_plant("ep_bench", bench), protocol, PERIOD)
    link = RigLink(protocol)
    controller = ModelBasedAngleController(EPModel.from_bench(bench), bandwidth=20.0, integral_gain=3.0)
    sample, now, alphas = None, 0.0, []
    for k in range(1500):
        rig.cycle()
        for stamp, values in drain(host_bus, link):
            sample = values
        now = k * PERIOD
        if sample is not None:
            voltage = controller.update(0.6, sample, PERIOD)
            command = {"valve_voltage": voltage, "drive_speed_setpoint": 157.08, "load_valve_opening": 0.3,
                       "directional_valve": 0.0, "enable": 1.0}
            alphas.append(math.tan(sample["swash_angle"]) / math.tan(bench["parameters"]["swash_max_angle"]))
        else:
            command = None
        # the rig's status frame is the heartbeat: use the bus time base
        frame, safe = link.command_frame(command, link.last_status_time or 0.0)
        send(host_bus, frame)
        if k % 10 == 0:
            send(host_bus, link.heartbeat_frame(HOST_ARM))
    assert link.samples >= 1490 and not link.rejected and not rig.rejected
    assert rig.protocol.table and rig.safe is False and link.rig_state == STATE_RUNNING
    assert np.mean(alphas[-200:]) == pytest.approx(0.6, abs=0.01)  # the set point reached over CAN


GOOD = {"valve_voltage": 8.0, "drive_speed_setpoint": 157.08, "load_valve_opening": 0.3,
        "directional_valve": 0.0, "enable": 1.0}


def run_rig(rig, link, host_bus, cycles: int, host_state: int | None = HOST_ARM, command=GOOD) -> None:
    """``cycles`` rig cycles with a command frame before each (none if ``command`` is None)
    and the host heartbeat every 10 cycles (none if ``host_state`` is None)."""
    for k in range(cycles):
        if command is not None:
            frame, _ = link.command_frame(command, 0.0 if link.last_status_time is None else link.last_status_time)
            send(host_bus, frame)
        if host_state is not None and k % 10 == 0:
            send(host_bus, link.heartbeat_frame(host_state))
        rig.cycle()
        drain(host_bus, link)


def test_the_rig_arms_only_on_the_hosts_request_and_latches_faults_until_a_reset(buses):
    """Valid commands alone do not move the rig: it runs once the host's heartbeat asks it
    to arm. A command timeout latches a fault that new commands and arm requests do not
    clear; the host's reset does, and a new arm request runs it again. An orderly disarm
    (host idle) leaves it ready, without a fault."""
    rig_bus, host_bus, _ = buses
    protocol = RigProtocol()
    rig = VirtualRig(rig_bus, make_plant("ep_bench", load_yaml("ep_bench/bench.yaml")), protocol, PERIOD,
                     command_timeout_s=0.02)
    link = RigLink(protocol)
    run_rig(rig, link, host_bus, 50, host_state=HOST_IDLE)
    assert rig.state == "ready" and link.rig_state == STATE_READY
    run_rig(rig, link, host_bus, 50)
    assert rig.state == "running" and link.rig_state == STATE_RUNNING
    run_rig(rig, link, host_bus, 30, command=None)              # commands stop: 20 ms
    assert rig.state == "fault" and rig.fault_reason == "command_timeout" and link.rig_state == STATE_FAULT
    assert "rig_fault" in link.take_events()
    run_rig(rig, link, host_bus, 100)                            # commands and arm requests again
    assert rig.state == "fault" and rig.safe
    run_rig(rig, link, host_bus, 20, host_state=HOST_RESET)
    assert rig.state == "ready"
    run_rig(rig, link, host_bus, 20)
    assert rig.state == "running"
    run_rig(rig, link, host_bus, 20, host_state=HOST_IDLE)
    assert rig.state == "ready" and rig.faults == {"command_timeout": 1}
    # the host's heartbeat stops while running: a fault of its own
    run_rig(rig, link, host_bus, 20)
    run_rig(rig, link, host_bus, 80, host_state=None)
    assert rig.state == "fault" and rig.fault_reason == "host_timeout"
    # the E-stop while running: a fault, also on the status frame
    run_rig(rig, link, host_bus, 20, host_state=HOST_RESET)
    run_rig(rig, link, host_bus, 20)
    rig.estop = True
    run_rig(rig, link, host_bus, 20)
    assert rig.state == "fault" and rig.fault_reason == "estop" and link.rig_estop
    assert "rig_estop" in link.take_events()


def test_the_rig_echoes_the_voltage_its_amplifier_applied_and_its_enable(buses):
    """RIG_SENSORS_5: while running, the commanded voltage plus the amplifier's dither
    (amplitude A, f = 100 Hz, sin(2 pi f k T) in cycle k: the rig's own law) within the 1 mV
    LSB, and enable 1; disarmed, 0 V and enable 0 whatever the host commands."""
    rig_bus, host_bus, _ = buses
    protocol = RigProtocol()
    amplitude = 2.5
    rig = VirtualRig(rig_bus, make_plant("ep_bench", load_yaml("ep_bench/bench.yaml")), protocol, PERIOD,
                     dither_amplitude_v=amplitude)
    link = RigLink(protocol)
    command = dict(GOOD, valve_voltage=6.0)
    echoed = []
    for k in range(120):
        frame, _ = link.command_frame(command, 0.0 if link.last_status_time is None else link.last_status_time)
        send(host_bus, frame)
        if k % 10 == 0:
            send(host_bus, link.heartbeat_frame(HOST_IDLE if k < 40 else HOST_ARM))
        cycle = rig.cycles
        rig.cycle()
        echoed += [(cycle, rig.state, values) for _stamp, values in drain(host_bus, link)]
    assert len(echoed) == 120
    ready = [v for _k, state, v in echoed if state == "ready"]
    running = [(k, v) for k, state, v in echoed if state == "running"]
    assert len(ready) >= 40 and len(running) >= 60
    assert all(v["applied_enable"] == 0.0 and v["applied_valve_voltage"] == 0.0 for v in ready)
    for k, v in running:
        expected = 6.0 + amplitude * math.sin(2.0 * math.pi * 100.0 * k * PERIOD)
        assert v["applied_enable"] == 1.0 and abs(v["applied_valve_voltage"] - expected) <= 0.5e-3 + 1e-9, (k, v)


def test_bad_command_frames_are_counted_and_a_bad_counter_needs_a_reset(buses):
    """A third party injects command frames: wrong length, bad checksum, a replayed counter.
    Each is counted; a bad checksum or counter while running latches a fault (a silent
    resync would take the next forged frame)."""
    rig_bus, host_bus, third = buses
    protocol = RigProtocol()
    rig = VirtualRig(rig_bus, make_plant("ep_bench", load_yaml("ep_bench/bench.yaml")), protocol, PERIOD,
                     command_timeout_s=0.02)
    link = RigLink(protocol)
    run_rig(rig, link, host_bus, 50)
    assert rig.state == "running" and rig.command["enable"] == 1.0
    frame, _ = link.command_frame(GOOD, link.last_status_time)
    third.send(can.Message(arbitration_id=0x201, data=bytes(5), is_extended_id=False))
    rig.cycle()
    assert rig.rejected["wrong_dlc"] == 1 and rig.state == "running"   # not a command at all
    third.send(can.Message(arbitration_id=0x201, data=frame.data, is_extended_id=False))   # counter replayed
    third.send(can.Message(arbitration_id=0x201, data=frame.data, is_extended_id=False))
    rig.cycle()
    assert rig.rejected["bad_counter"] == 1 and rig.state == "fault" and rig.fault_reason == "bad_counter"
    corrupted = bytearray(frame.data)
    corrupted[0] ^= 0xFF
    third.send(can.Message(arbitration_id=0x201, data=bytes(corrupted), is_extended_id=False))
    rig.cycle()
    assert rig.rejected["bad_checksum"] == 1
    # malformed host heartbeats are counted too
    third.send(can.Message(arbitration_id=protocol.heartbeat.frame_id, data=bytes(2), is_extended_id=False))
    rig.cycle()
    assert rig.rejected["heartbeat_bad_checksum"] == 1
    for _ in range(10):   # a status frame every 10 cycles
        rig.cycle()
    drain(host_bus, link)
    assert link.rig_state == STATE_FAULT


def test_host_sends_only_the_safe_state_without_a_rig_heartbeat(buses):
    protocol = RigProtocol()
    link = RigLink(protocol, heartbeat_timeout_s=0.05)
    good = {"valve_voltage": 8.0, "drive_speed_setpoint": 157.08, "load_valve_opening": 0.3,
            "directional_valve": 0.0, "enable": 1.0}
    frame, safe = link.command_frame(good, now=10.0)  # no status frame ever received
    assert safe
    values, _ = protocol.decode_command(frame.arbitration_id, frame.data, None)
    assert values == pytest.approx(protocol.table.safe_command(), abs=1e-3)  # within an LSB
    frame, safe = link.command_frame(None, now=10.0)  # stale host command
    assert safe
    frame, safe = link.command_frame({**good, "valve_voltage": math.nan}, now=10.0)
    assert safe
    # unknown ids and error frames are counted, not fatal
    assert link.on_message(can.Message(arbitration_id=0x7AB, data=bytes(8), is_extended_id=False)) is None
    assert link.on_message(can.Message(is_error_frame=True)) is None
    assert link.rejected["unknown_id"] == 1 and link.error_frames == 1


def status_frame(protocol: RigProtocol, counter: int, stamp: float) -> can.Message:
    frame = protocol.encode_status(counter, STATE_RUNNING)
    return can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False, timestamp=stamp)


def test_a_host_that_reads_late_does_not_call_a_running_rig_lost():
    """Status every 10 ms up to t = 1.0 s, sensor frames up to 1.03 s, all read late: at
    wall time 1.2 s with frames still queued (the host behind), the rig is judged by the
    stamps read so far: alive while its status is current against the newest frame read,
    lost when sensor frames keep coming without status; with nothing queued, by the wall
    clock (a rig that went silent)."""
    protocol = RigProtocol()
    link = RigLink(protocol, heartbeat_timeout_s=0.05)
    for k in range(101):
        link.on_message(status_frame(protocol, k, 0.01 * k))
    cycle = protocol.encode_sensors({n: 0.0 for n in protocol.sensor_signal_names})
    for t in (1.0, 1.03):
        for frame in cycle:
            link.on_message(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                        is_extended_id=False, timestamp=t))
    assert link.rig_alive(1.2, backlog=True)             # behind: 30 ms without status, bus time
    assert not link.rig_alive(1.2, backlog=False)        # caught up: 200 ms of silence
    assert link.heartbeat_losses == 1
    for frame in cycle:                                  # sensor frames, no status, for 60 ms
        link.on_message(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                    is_extended_id=False, timestamp=1.06))
    assert not link.rig_alive(1.2, backlog=True)
    link.on_message(status_frame(protocol, 101, 1.07))
    assert link.rig_alive(1.2, backlog=True) and link.alive
    assert link.status_gap_max == pytest.approx(0.07)
    # the loss (one: it held until the status at 1.07 s) is an event for the owner to
    # latch, though the rig is back by now
    assert link.take_events() == ["rig_heartbeat_lost"] and link.heartbeat_losses == 1


def test_the_lockstep_hil_recording_is_fixed_by_the_sensor_seed():
    """The demo's rig recording (lockstep_hil.run) depends on the sensor seed alone: the
    same seed gives the same samples to the bit, another seed other noise of the configured
    size (relative_std x the signal table's range), on the same plant underneath."""
    from hydraulics_can.lockstep_hil import run
    from hydraulics_hil.signals import load_signal_table

    bench = load_yaml("ep_bench/bench.yaml")
    std = 0.004
    bench = dict(bench, effects={**bench["effects"], "sensor_noise": {"relative_std": std}},
                 enabled_effects=["sensor_noise"])
    first, again, other = (run(dict(bench, sensor_seed=s), duration_s=0.6) for s in (7, 7, 8))
    signal = load_signal_table().by_name("pump_pressure")
    assert np.array_equal(first["pump_pressure"], again["pump_pressure"])
    assert np.array_equal(first["valve_voltage"], again["valve_voltage"])
    assert not np.array_equal(first["pump_pressure"], other["pump_pressure"])
    # white noise of std sigma makes sample-to-sample steps of std sqrt(2) sigma, far above
    # what the plant's pressure does in 1 ms once settled (and above the 12-bit CAN
    # quantisation, 0.024 % of range); both seeds, the last 0.3 s
    for run_ in (first, other):
        steps = np.diff(run_["pump_pressure"][-300:]) / (signal.maximum - signal.minimum)
        assert 0.85 < np.std(steps) / (math.sqrt(2) * std) < 1.15, np.std(steps) / (math.sqrt(2) * std)


def test_the_id_read_from_a_udp_multicast_datagram_is_python_cans_own():
    """The prefilter reads the CAN id at a fixed place of python-can's udp_multicast
    datagram: for every size of msgpack integer it must be the id python-can packed,
    and a datagram of another layout must give None (it is then unpacked whole)."""
    from can.interfaces.udp_multicast.utils import pack_message

    from hydraulics_can.link import peek_arbitration_id

    for can_id, extended in ((0x0, False), (0x7F, False), (0x80, False), (0x7FF, False), (0x1FFFFFFF, True)):
        for timestamp, data in ((0.0, b""), (1.7e9, bytes(8)), (12.5, b"\x01\x02")):
            datagram = pack_message(can.Message(arbitration_id=can_id, is_extended_id=extended, data=data,
                                                timestamp=timestamp))
            assert peek_arbitration_id(datagram) == can_id
    assert peek_arbitration_id(b"") is None and peek_arbitration_id(b"\x8b\xa9timestamp") is None
    assert peek_arbitration_id(b"\x81\xa3foo\x01" + bytes(40)) is None


def test_the_kernel_filter_passes_exactly_the_wanted_ids_and_every_other_layout():
    """The socket filter program on a plain UDP socket (loopback): datagrams packed by
    python-can for ids of every msgpack integer size pass exactly when wanted; a datagram
    too short for the layout, one of another layout and an empty one all pass (python-can
    then unpacks them, or counts them malformed: the filter must not hide them)."""
    import socket

    from can.interfaces.udp_multicast.utils import pack_message

    from hydraulics_can.link import _attach_id_filter

    wanted = {0x7, 0x80, 0x201, 0x1FFFFFFF}
    frames = [(i, i > 0x7FF) for i in (0x0, 0x7, 0x7F, 0x80, 0xFF, 0x110, 0x201, 0x7FF, 0x10000, 0x1FFFFFFF)]
    odd = [b"", b"\x8b\xa9timestamp", pack_message(can.Message(arbitration_id=0x110))[:30],
           b"\x81\xa3foo\x01" + bytes(60)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.bind(("127.0.0.1", 0))
        assert _attach_id_filter(rx, wanted)
        sent = [pack_message(can.Message(arbitration_id=i, is_extended_id=x, data=bytes(8), timestamp=1.7e9))
                for i, x in frames] + odd
        for datagram in sent:
            tx.sendto(datagram, rx.getsockname())
        rx.settimeout(0.5)
        got = []
        try:
            while True:
                got.append(rx.recv(4096))
        except socket.timeout:
            pass
    assert got == [d for (i, _x), d in zip(frames, sent) if i in wanted] + odd


def test_the_prefilter_drops_other_ids_before_unpacking_and_keeps_the_rest():
    """Over a real udp_multicast group (this test runs in the private network namespace):
    a receiver prefiltered to two ids gets exactly their frames, in order, and counts the
    rest as dropped; a malformed frame of a wanted id still reaches python-can's unpack
    (and its error)."""
    import uuid

    from hydraulics_can.link import prefilter_by_id
    from hydraulics_can.protocol import is_malformed_frame

    group = f"239.74.{uuid.uuid4().int % 200 + 20}.{uuid.uuid4().int % 200 + 20}"
    with can.Bus(interface="udp_multicast", channel=group) as sender, \
            can.Bus(interface="udp_multicast", channel=group) as receiver:
        assert prefilter_by_id(receiver, (0x101, 0x7F0))
        sent = [(0x100 + (k % 4), bytes([k])) for k in range(40)] + [(0x7F0, b"\xaa")]
        for can_id, data in sent:
            sender.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        got = []
        while (message := receiver.recv(0.5)) is not None:
            got.append((message.arbitration_id, bytes(message.data)))
        assert got == [(i, d) for i, d in sent if i in (0x101, 0x7F0)]
        # the 30 others were dropped by the kernel's socket filter: none reached python-can
        assert receiver.kernel_filter and receiver.prefiltered == 0
        sender.send(can.Message(arbitration_id=0x101, data=bytes(12), is_extended_id=False))   # a classic frame of 12 B
        with pytest.raises(Exception) as raised:   # python-can's own refusal, as the nodes meet it
            receiver.recv(0.5)
        assert is_malformed_frame(raised.value), raised.value
    virtual = can.Bus(interface="virtual", channel="prefilter_none")
    try:
        assert not prefilter_by_id(virtual, (0x101,))   # other interfaces: left as they are
    finally:
        virtual.shutdown()
