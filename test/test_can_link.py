"""Host link and virtual rig over python-can's virtual bus (one process): the loop
closes through the DBC protocol, the rig goes safe without commands, the host
never sends commands when the rig's heartbeat is lost, bad frames are counted."""
from __future__ import annotations

import math

import can
import numpy as np
import pytest

from hydraulics_can.link import RigLink
from hydraulics_can.protocol import RigProtocol
from hydraulics_can.virtual_rig import STATE_RUNNING, STATE_SAFE, VirtualRig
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
    bench = load_yaml("bench_ep.yaml")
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
        host_bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
    assert link.samples >= 1490 and not link.rejected and not rig.rejected
    assert rig.protocol.table and rig.safe is False and link.rig_state == STATE_RUNNING
    assert np.mean(alphas[-200:]) == pytest.approx(0.6, abs=0.01)  # the set point reached over CAN


def test_rig_goes_safe_when_commands_stop_and_counts_bad_frames(buses):
    rig_bus, host_bus, third = buses
    protocol = RigProtocol()
    rig = VirtualRig(rig_bus, make_plant("ep_bench", load_yaml("bench_ep.yaml")), protocol, PERIOD,
                     command_timeout_s=0.02)
    link = RigLink(protocol)
    good = {"valve_voltage": 8.0, "drive_speed_setpoint": 157.08, "load_valve_opening": 0.3,
            "directional_valve": 0.0, "enable": 1.0}
    for k in range(300):
        frame, _ = link.command_frame(good, 0.0 if link.last_status_time is None else link.last_status_time)
        host_bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
        rig.cycle()
        drain(host_bus, link)
    assert not rig.safe and rig.command["enable"] == 1.0
    # a third party injects malformed command frames: wrong length, bad checksum, replayed counter
    third.send(can.Message(arbitration_id=0x201, data=bytes(5), is_extended_id=False))
    corrupted = bytearray(frame.data)
    corrupted[0] ^= 0xFF
    third.send(can.Message(arbitration_id=0x201, data=bytes(corrupted), is_extended_id=False))
    third.send(can.Message(arbitration_id=0x201, data=frame.data, is_extended_id=False))
    rig.cycle()
    assert rig.rejected["wrong_dlc"] == 1 and rig.rejected["bad_checksum"] == 1 and rig.rejected["bad_counter"] == 1
    # commands stop: safe state within the timeout
    for _ in range(25):
        rig.cycle()
    assert rig.safe
    drain(host_bus, link)
    assert link.rig_state == STATE_SAFE
    assert link.rig_safe_entries == 1   # running before: one entry into the safe state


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
    message = protocol.db.get_message_by_name("RIG_STATUS")
    data = message.encode({"rig_counter": counter % 16, "rig_state": STATE_RUNNING, "estop": 0,
                           "fault_bits": 0, "commands_rejected": 0})
    return can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False, timestamp=stamp)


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


def test_the_lockstep_hil_recording_is_fixed_by_the_sensor_seed():
    """The demo's rig recording (lockstep_hil.run) depends on the sensor seed alone: the
    same seed gives the same samples to the bit, another seed other noise of the configured
    size (relative_std x the signal table's range), on the same plant underneath."""
    from hydraulics_can.lockstep_hil import run
    from hydraulics_hil.signals import load_signal_table

    bench = load_yaml("bench_ep.yaml")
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
