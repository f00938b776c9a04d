"""SocketCAN checks on a real Linux kernel (vcan0). Not collected on the host (its
kernel has no CAN): test/test_socketcan_vm.py boots a Debian kernel under QEMU
and runs this file there, all checks in one boot."""
from __future__ import annotations

import subprocess
import time

import can
import numpy as np
import pytest

from hydraulics_can.link import RigLink
from hydraulics_can.protocol import RIG_STATUS, RigProtocol

CHANNEL = "vcan0"


@pytest.fixture(scope="module")
def protocol():
    return RigProtocol()


def rig_filters(protocol):
    ids = {protocol.db.get_message_by_name(m).frame_id for m in protocol.sensor_messages}
    ids.add(protocol.db.get_message_by_name(RIG_STATUS).frame_id)
    return [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in sorted(ids)], ids


def mid_values(protocol):
    table = protocol.table
    return {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}


def drain(bus, expected, timeout=5.0):
    out, end = [], time.monotonic() + timeout
    while len(out) < expected and time.monotonic() < end:
        message = bus.recv(0.05)
        if message is not None:
            out.append(message)
    return out


def test_kernel_filters_pass_only_the_rig_frames_with_kernel_timestamps(protocol):
    filters, ids = rig_filters(protocol)
    frames = protocol.encode_sensors(mid_values(protocol))
    with can.Bus(interface="socketcan", channel=CHANNEL, can_filters=filters) as host, \
            can.Bus(interface="socketcan", channel=CHANNEL) as other:
        before = time.time()
        received = []
        for _ in range(50):
            other.send(can.Message(arbitration_id=0x555, data=bytes(8), is_extended_id=False))
            other.send(can.Message(arbitration_id=0x18FF0101, data=bytes(8), is_extended_id=True))
            for frame in frames:
                other.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
            received += drain(host, 0, timeout=0.0)   # keep receiving while sending (emulated socket buffers)
        received += drain(host, 50 * len(frames) - len(received))
        after = time.time()
    assert len(received) == 50 * len(frames)
    assert {m.arbitration_id for m in received} <= ids            # 0x555 and the extended id never got through
    stamps = np.array([m.timestamp for m in received])
    assert np.all(np.diff(stamps) >= 0) and before - 0.01 <= stamps[0] and stamps[-1] <= after + 0.01


def test_malformed_frames_from_a_third_socket_are_rejected_and_counted(protocol):
    filters, _ids = rig_filters(protocol)
    frames = protocol.encode_sensors(mid_values(protocol))
    link = RigLink(protocol)
    with can.Bus(interface="socketcan", channel=CHANNEL, can_filters=filters) as host, \
            can.Bus(interface="socketcan", channel=CHANNEL) as rig, \
            can.Bus(interface="socketcan", channel=CHANNEL) as third:
        for frame in frames:                                        # one good cycle
            rig.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
        third.send(can.Message(arbitration_id=frames[0].arbitration_id, data=frames[0].data[:4],
                               is_extended_id=False))                # wrong DLC
        third.send(can.Message(arbitration_id=0x555, data=bytes(8), is_extended_id=False))  # unknown: kernel-filtered
        for frame in (frames[0], frames[-1]):                       # a cycle with a frame missing
            third.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
        samples = [s for s in (link.on_message(m) for m in drain(host, len(frames) + 3)) if s is not None]
    assert len(samples) == 1 and samples[0][1]["pump_pressure"] == pytest.approx(mid_values(protocol)["pump_pressure"],
                                                                                  abs=1e3)
    assert link.rejected["wrong_dlc"] == 1
    assert link.rejected["incomplete_cycle"] == 1
    assert "unknown_id" not in link.rejected                        # the kernel filter kept it out


def test_interface_down_and_up_mid_run(protocol):
    """The bridge's failure path on a real kernel: while vcan0 is down sends fail with a
    CanError/OSError, and the receiving socket then reports "Network is down" once;
    like the bridge (drop the bus, count, reopen with backoff) the host reopens its
    socket and frames flow again. Nothing crashes, every failure is counted."""
    filters, _ids = rig_filters(protocol)
    frame = protocol.encode_sensors(mid_values(protocol))[0]
    message = can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False)
    send_errors, recv_errors, reopened = 0, 0, 0
    host = can.Bus(interface="socketcan", channel=CHANNEL, can_filters=filters)
    with can.Bus(interface="socketcan", channel=CHANNEL) as rig:
        rig.send(message)
        assert len(drain(host, 1)) == 1
        subprocess.run(["ip", "link", "set", CHANNEL, "down"], check=True)
        for _ in range(5):
            try:
                rig.send(message, timeout=0.1)
            except (can.CanError, OSError):
                send_errors += 1
        subprocess.run(["ip", "link", "set", CHANNEL, "up"], check=True)
        back = []
        for _attempt in range(5):
            try:
                rig.send(message)
                back = drain(host, 1, timeout=1.0)
                if back:
                    break
            except (can.CanError, OSError):
                recv_errors += 1
                host.shutdown()   # the bridge's drop_bus + reconnect
                host = can.Bus(interface="socketcan", channel=CHANNEL, can_filters=filters)
                reopened += 1
    host.shutdown()
    assert send_errors == 5
    assert recv_errors <= 1 and reopened == recv_errors
    assert len(back) == 1 and back[0].arbitration_id == frame.arbitration_id


def test_hil_loop_closes_over_vcan_with_the_controller():
    """Virtual rig (EP bench) <-vcan0, kernel filters-> link -> pressure controller: the loop
    holds the scenario's 80 bar over real SocketCAN."""
    from hydraulics_can.lockstep_hil import run
    from hydraulics_hil.paths import load_yaml

    columns = run(load_yaml("bench_ep.yaml"), "scenario_pressure.yaml", interface="socketcan", channel=CHANNEL,
                  duration_s=2.5)
    pressure = columns["pump_pressure"]
    assert np.all(np.isfinite(pressure))
    assert np.mean(pressure[-300:]) == pytest.approx(8.0e6, abs=0.2e6)
