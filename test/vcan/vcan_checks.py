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
    frames = protocol.encode_sensors(mid_values(protocol), 1)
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

    columns = run(load_yaml("ep_bench/bench.yaml"), "scenario_pressure.yaml", interface="socketcan", channel=CHANNEL,
                  duration_s=2.5)
    pressure = columns["pump_pressure"]
    assert np.all(np.isfinite(pressure))
    assert np.mean(pressure[-300:]) == pytest.approx(8.0e6, abs=0.2e6)


def test_bridge_node_over_vcan_kernel_stamps_commands_and_recovery(protocol):
    """The bridge *node* (rclpy, its own process, python-can socketcan on vcan0) between a
    rig played by this test (sensor cycles at 100 Hz with the cycle number in the pump
    pressure, status heartbeats) and ROS topics:
    - each sample's stamp is the kernel receive time of its cycle's last frame (the same
      skb time a monitor socket reads for that frame), not the time Python got it;
    - a command published on the topic by the authorised controller, which asks the bridge
      to arm, goes out as a command frame (valve voltage and enable as sent, counter and
      checksum valid);
    - vcan0 down for a second and up again: the bridge counts the bus error, reconnects,
      and samples flow again, without a crash."""
    import os
    import sys
    import threading
    from pathlib import Path

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from std_msgs.msg import String

    from hydraulics_can.protocol import COMMAND_MESSAGE, STATE_RUNNING
    from hydraulics_hil.ros import DIAGNOSTIC_QOS, REQUEST_QOS, SIGNAL_QOS, signal_message

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))   # test/nodes.py
    from nodes import NodeProcess, spin_until

    os.environ.setdefault("ROS_LOG_DIR", "/run/tmp/roslog")
    command_id = protocol.db.get_message_by_name(COMMAND_MESSAGE).frame_id
    last_id = RigLink(protocol).sensor_ids[-1]
    first_id = protocol.db.get_message_by_name(protocol.signal_of["pump_pressure"][0]).frame_id
    assert first_id != last_id
    values = mid_values(protocol)
    stop = threading.Event()
    kernel_time: dict[int, float] = {}     # cycle -> monitor's kernel timestamp of its last frame
    command_frames: list[bytes] = []
    rig_errors = []

    def rig():
        with can.Bus(interface="socketcan", channel=CHANNEL) as bus:
            k = 0
            while not stop.is_set():
                k += 1
                try:
                    status = protocol.encode_status(k, STATE_RUNNING)
                    bus.send(can.Message(arbitration_id=status.arbitration_id, is_extended_id=False,
                                         data=status.data))
                    values["pump_pressure"] = 1.0e3 * (k % 40000)   # the cycle number, 1 kPa per cycle
                    for frame in protocol.encode_sensors(values, k):
                        bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                             is_extended_id=False))
                except (can.CanError, OSError) as error:
                    rig_errors.append(error)
                time.sleep(0.01)

    def monitor():
        filters = [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in (first_id, last_id, command_id)]
        bus = can.Bus(interface="socketcan", channel=CHANNEL, can_filters=filters)
        cycle = None
        while not stop.is_set():
            try:
                message = bus.recv(0.05)
            except (can.CanError, OSError):   # vcan0 went down: reopen, as the bridge does
                bus.shutdown()
                time.sleep(0.1)
                bus = can.Bus(interface="socketcan", channel=CHANNEL, can_filters=filters)
                continue
            if message is None:
                continue
            if message.arbitration_id == command_id:
                command_frames.append(bytes(message.data))
            elif message.arbitration_id == first_id:
                cycle = round(protocol.decode_sensors(first_id, bytes(message.data))[0]["pump_pressure"] / 1e3)
            elif cycle is not None:
                kernel_time[cycle] = message.timestamp
                cycle = None
        bus.shutdown()

    samples, bridge_diagnostics = [], []
    rclpy.init()
    node = rclpy.create_node("vcan_check")
    node.create_subscription(JointState, "/hydraulics/sensors", samples.append, SIGNAL_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: bridge_diagnostics.extend(
        {kv.key: kv.value for kv in s.values} for s in m.status if "bridge" in s.name), DIAGNOSTIC_QOS)
    commands = node.create_publisher(JointState, "/hydraulics/command", SIGNAL_QOS)
    arm = node.create_publisher(String, "/hydraulics/arm", REQUEST_QOS)   # this node: the authorised controller
    command = dict(protocol.table.safe_command(), valve_voltage=7.5, enable=1.0, drive_speed_setpoint=100.0)
    threads = [threading.Thread(target=rig, daemon=True), threading.Thread(target=monitor, daemon=True)]
    try:
        with NodeProcess("can_bridge", params={"interface": "socketcan", "channel": CHANNEL,
                                               "heartbeat_timeout_s": 0.5, "command_timeout_s": 0.5,
                                               # the rig thread's sends under emulation: ms apart
                                               "cycle_window_s": 0.05, "authorised_controller": "/vcan_check",
                                               "diagnostics_period_s": 0.5}) as bridge:
            for thread in threads:
                thread.start()
            assert spin_until(node, lambda: len(samples) >= 100, timeout=120.0), bridge.output
            for k in range(100):
                commands.publish(signal_message(command.keys(), command.values(), node.get_clock().now().to_msg()))
                if k % 10 == 0:
                    arm.publish(String(data="arm"))
                spin_until(node, lambda: False, timeout=0.01)
            before_down = len(samples)
            subprocess.run(["ip", "link", "set", CHANNEL, "down"], check=True)
            spin_until(node, lambda: False, timeout=1.0)
            subprocess.run(["ip", "link", "set", CHANNEL, "up"], check=True)
            down_at = len(bridge_diagnostics)
            assert spin_until(node, lambda: len(samples) >= before_down + 100, timeout=60.0), bridge.output
            assert spin_until(node, lambda: any(int(d["reconnects"]) >= 1 for d in bridge_diagnostics[down_at:]),
                              timeout=10.0), bridge_diagnostics[-1:]
            assert bridge.alive(), bridge.output
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=2.0)
        node.destroy_node()
        rclpy.shutdown()
    # kernel receive times: the bridge's stamp of a cycle = the monitor's skb time of its last frame
    matched = []
    for msg in samples:
        cycle = round(dict(zip(msg.name, msg.position))["pump_pressure"] / 1e3)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if cycle in kernel_time:
            matched.append(stamp - kernel_time[cycle])
    matched = np.array(matched)
    print(f"bridge node on vcan0: {len(samples)} samples, {matched.size} matched to kernel times, max |stamp - "
          f"skb time| {np.max(np.abs(matched)) * 1e6:.3f} us; {len(command_frames)} command frames; rig send errors "
          f"while down {len(rig_errors)}; last diagnostics {bridge_diagnostics[-1] if bridge_diagnostics else None}")
    assert matched.size > 150
    assert np.max(np.abs(matched)) < 2e-6, matched[np.argsort(-np.abs(matched))[:10]]
    # the command as published, in valid frames (counter and checksum checked by decode)
    decoded, last = [], None
    for data in command_frames:
        try:
            values_, last = protocol.decode_command(command_id, data, last)
            decoded.append(values_)
        except Exception:  # noqa: BLE001 - a counter restart after the reconnect
            last = None
    assert any(v["valve_voltage"] == pytest.approx(7.5, abs=0.01) and v["enable"] == 1.0 for v in decoded)
    # every bus error led to one reconnect, and they came with a growing wait (0.1 s doubling:
    # attempts at about 0.1, 0.3, 0.7, 1.5 s into the 1 s outage), not at the fixed 0.1 s that
    # gave 10 in that second before; more than one: the open-then-fail path was retried
    final = bridge_diagnostics[-1]   # measured: 4 reconnects for 4 bus errors
    assert int(final["reconnects"]) == int(final["bus_errors"]), final
    assert 2 <= int(final["reconnects"]) <= 5, final
