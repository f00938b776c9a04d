"""Sim node and controller node as separate processes, closing the loop over DDS."""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from hydraulics_hil.ros import DIAGNOSTIC_QOS, SIGNAL_QOS, signal_message
from hydraulics_hil.signals import load_signal_table

from nodes import NodeProcess, spin_until

TIMEOUT_S = 0.02
PERIOD_S = 1e-3



class Recorder:
    """Everything the test process sees on the loop's topics, with receive times [ns]."""

    def __init__(self, node) -> None:
        self.sensors: list[tuple[int, dict[str, float]]] = []
        self.commands: list[tuple[int, int, dict[str, float]]] = []  # (received, stamp, values)
        self.diagnostics: list[tuple[str, dict[str, str]]] = []
        self.controller_diagnostics: list[dict[str, str]] = []
        node.create_subscription(JointState, "/hydraulics/sensors", self.on_sensors, SIGNAL_QOS)
        node.create_subscription(JointState, "/hydraulics/command", self.on_command, SIGNAL_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, DIAGNOSTIC_QOS)

    def on_sensors(self, msg, info):
        values = dict(zip(msg.name, msg.position))
        values["stamp_s"] = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.sensors.append((info["received_timestamp"], values))

    def on_command(self, msg, info):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.commands.append((info["received_timestamp"], stamp, dict(zip(msg.name, msg.position))))

    def on_diagnostics(self, msg):
        for status in msg.status:
            self.diagnostics.append((status.message, {kv.key: kv.value for kv in status.values}))
            if "controller" in status.name:
                self.controller_diagnostics.append({kv.key: kv.value for kv in status.values})


def is_safe(command: dict[str, float]) -> bool:
    safe = load_signal_table().safe_command()
    return all(command[k] == v for k, v in safe.items())


def test_pressure_loop_in_lockstep_across_processes(ros_node, tmp_path):
    """Sim and controller in lockstep (deterministic, independent of this VM's stalls):
    the scenario's 80 bar, a load step at 4 s, 100 bar from 7 s; band +-0.03 MPa once settled.
    The samples are taken from the recorder's bag: a Python monitor here drops messages when
    the lockstep loop (~2,000 steps/s) outruns it."""
    from hydraulics_hil.csvio import bag_to_table

    seen = Recorder(ros_node)
    bag = tmp_path / "lockstep"
    with NodeProcess("recorder", params={"output": str(bag)}) as recorder:
        # the sim's first sample waits for 3 matched sensor readers (controller, recorder,
        # this test), the controller's first command for 3 command readers (sim, recorder,
        # this test): the bag holds the run from step 0 (CI runs without the gates: the
        # bag began at step 10, and at step 773 under load)
        with NodeProcess("sim_node", params={"lockstep": True, "lockstep_subscribers": 3}) as sim:
            with NodeProcess("controller_node", params_file="config/controller.yaml",
                             params={"scenario": "scenario_pressure.yaml", "lockstep": True,
                                     "lockstep_subscribers": 3}) as ctrl:
                assert spin_until(ros_node, lambda: seen.sensors and seen.sensors[-1][1]["stamp_s"] > 10.0,
                                  timeout=180.0), (sim.output, ctrl.output)
        spin_until(ros_node, lambda: False, timeout=0.5)
    assert recorder.process.returncode == 0, recorder.output
    columns = bag_to_table(bag)
    t, pressure = columns["time"], columns["pump_pressure"]
    assert np.array_equal(np.round(t / PERIOD_S), np.arange(t.size)), "the bag lacks lockstep samples"
    for start, end, target in ((3.5, 4.0, 8.0e6), (6.5, 7.0, 8.0e6), (9.5, 10.0, 1.0e7)):
        window = (t >= start) & (t < end)
        assert window.sum() >= 499
        assert np.max(np.abs(pressure[window] - target)) <= 0.03e6, (start, np.max(np.abs(pressure[window] - target)))


def test_controller_goes_safe_within_three_cycles_when_the_sim_dies(ros_node):
    seen = Recorder(ros_node)
    with NodeProcess("sim_node") as sim, NodeProcess(
            "controller_node", params_file="config/controller.yaml",
            params={"scenario": "scenario_pressure.yaml", "sensor_timeout_s": TIMEOUT_S}) as ctrl:
        # until the controller has taken control (its start-up can outlast the sim's 2000
        # samples in a loaded run: seen once, "never took control" at that point)
        assert spin_until(ros_node, lambda: len(seen.sensors) > 2000 and any(
            not is_safe(c) for _, _, c in seen.commands[-100:]), timeout=60.0), \
            ("the controller never took control", sim.output, ctrl.output)
        sim.process.send_signal(signal.SIGKILL)
        sim.process.wait(timeout=10)
        spin_until(ros_node, lambda: False, timeout=1.5)
        assert ctrl.alive(), ctrl.output
    # The timeout is counted in the controller's cycles (one command each): after the command
    # that answered the last sample the controller got (its stamp from the controller's
    # diagnostics), at most timeout + 3 cycles may still carry control commands, then only
    # the safe state. By the stamps (sim step time and controller publish time, one wall
    # clock), not by when this process received them: a monitor that lags by a second (seen
    # once in a full CI run: 2000 samples took it > 4 s) would receive the last sample after
    # nearly all the commands that followed it were published. (Counted from the last
    # sample's own stamp instead, a loaded CI run gave 29: the samples still on their way to
    # the controller at the kill were answered after that stamp.)
    last_answer = int(seen.controller_diagnostics[-1]["last_sample_command_stamp_ns"])
    after = [c for _, stamp, c in seen.commands if stamp > last_answer]
    assert len(after) > 100, "the controller stopped publishing after the sim died"
    # without samples its timer stands in at the full 1 kHz (by the commands' stamps; the
    # stand-in used to skip every other tick: 2 ms). The median interval, not the mean rate:
    # stalls of this VM lengthen a few intervals (a slow CI run: 664 Hz on average)
    after_stamps = sorted(stamp for _, stamp, _c in seen.commands if stamp > last_answer)
    interval = float(np.median(np.diff(after_stamps))) * 1e-9
    assert interval <= 1.5 * PERIOD_S, f"stand-in commands every {interval * 1e3:.2f} ms (median)"
    first_safe = next(i for i, c in enumerate(after) if is_safe(c))
    assert first_safe <= round(TIMEOUT_S / PERIOD_S) + 3, f"safe state only after {first_safe} cycles"
    assert all(is_safe(c) for c in after[first_safe:])
    safe_stamp = [stamp for _, stamp, c in seen.commands if stamp > last_answer and is_safe(c)][0]
    # and in wall time: normally ~20 ms here; once, in a full-suite run, 1.04 s (a stall of the
    # whole controller process on this VM), so the bound only catches a controller that hangs
    assert (safe_stamp - last_answer) * 1e-9 < TIMEOUT_S + 2.0
    assert any("safe state" in message for message, _ in seen.diagnostics[-3:]), seen.diagnostics[-3:]
    commands = np.array([[c[k] for k in sorted(c)] for _, _, c in seen.commands])
    assert np.all(np.isfinite(commands))


def test_controller_rejects_nan_and_out_of_range_sensor_values(ros_node):
    seen = Recorder(ros_node)
    sensors = ros_node.create_publisher(JointState, "/hydraulics/sensors", SIGNAL_QOS)
    good = {"pump_pressure": 5.0e6, "swash_angle": 0.1, "drive_speed": 157.0, "load_flow": 3.0e-4,
            "control_pressure": 2.0e6}
    values = dict(good)

    def publish():
        sensors.publish(signal_message(values.keys(), values.values(), ros_node.get_clock().now().to_msg()))

    ros_node.create_timer(PERIOD_S, publish)
    with NodeProcess("controller_node", params_file="config/controller.yaml",
                     params={"sensor_timeout_s": TIMEOUT_S, "diagnostics_period_s": 0.2}) as ctrl:
        assert spin_until(ros_node, lambda: any(not is_safe(c) for _, _, c in seen.commands), 60.0), ctrl.output
        values["pump_pressure"] = math.nan
        spin_until(ros_node, lambda: False, timeout=0.5)
        values["pump_pressure"] = 1.0e9  # beyond the sensor's range
        spin_until(ros_node, lambda: False, timeout=0.5)
        values.update(good)
        spin_until(ros_node, lambda: False, timeout=0.5)
        assert ctrl.alive(), ctrl.output
    counts = seen.diagnostics[-1][1]
    assert int(counts.get("rejected_not_finite", 0)) > 100
    assert int(counts.get("rejected_out_of_range", 0)) > 100
    commands = [c for _, _, c in seen.commands]
    assert all(math.isfinite(v) for c in commands for v in c.values())
    # only bad samples for 0.5 s: the controller went safe, and came back when good ones returned
    assert any(is_safe(c) for c in commands[len(commands) // 3:])
    assert not is_safe(commands[-1])
