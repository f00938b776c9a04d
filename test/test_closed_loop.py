"""Sim node and controller node as separate processes, closing the loop over DDS."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from hydraulics_hil.ros import DIAGNOSTIC_QOS, SIGNAL_QOS
from hydraulics_hil.signals import load_signal_table

from nodes import NodeProcess, spin_until

TIMEOUT_S = 0.02
PERIOD_S = 1e-3



class Recorder:
    """Everything the test process sees on the loop's topics, with receive times [ns]."""

    def __init__(self, node, sensors: bool = True) -> None:
        self.sensors: list[dict[str, float]] = []  # with "stamp_s"
        self.commands: list[tuple[int, dict[str, float]]] = []  # (stamp [ns], values)
        self.diagnostics: list[tuple[str, dict[str, str]]] = []
        self.controller_diagnostics: list[dict[str, str]] = []
        if sensors:  # (a 1 kHz stream into this Python process: only where a test needs it)
            node.create_subscription(JointState, "/hydraulics/sensors", self.on_sensors, SIGNAL_QOS)
        node.create_subscription(JointState, "/hydraulics/command", self.on_command, SIGNAL_QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, DIAGNOSTIC_QOS)

    def on_sensors(self, msg):
        values = dict(zip(msg.name, msg.position))
        values["stamp_s"] = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.sensors.append(values)

    def on_command(self, msg):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.commands.append((stamp, dict(zip(msg.name, msg.position))))

    def on_diagnostics(self, msg):
        for status in msg.status:
            self.diagnostics.append((status.message, {kv.key: kv.value for kv in status.values}))
            if "controller" in status.name:
                self.controller_diagnostics.append({kv.key: kv.value for kv in status.values})
                self.controller_diagnostics[-1]["stamp_ns"] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


SAFE = load_signal_table().safe_command()


def is_safe(command: dict[str, float]) -> bool:
    return all(command[k] == v for k, v in SAFE.items())


@pytest.mark.slow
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
                assert spin_until(ros_node, lambda: seen.sensors and seen.sensors[-1]["stamp_s"] > 10.0,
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
    # this process records the commands and the controller's diagnostics only (the 1 kHz
    # samples too, and a loaded CI run's recorder fell seconds behind: it had not yet
    # received the safe commands when the test stopped looking, 1.5 s after the kill)
    seen = Recorder(ros_node, sensors=False)

    killed_at: list[int] = []
    last_answers: list[int] = []

    def safe_after_last_answer() -> bool:
        """The answer to the last sample, once two diagnostics after the kill agree on it
        (one received after the kill can have been sent before it), then the safe state's
        commands after it and 0.2 s of commands after the first of them."""
        after_kill = [int(d["last_sample_command_stamp_ns"]) for d in seen.controller_diagnostics[killed_at[0]:]
                      if d.get("safe_state") == "True"]
        if len(after_kill) < 2 or after_kill[-1] != after_kill[-2]:
            return False
        last_answers[:] = after_kill[-1:]
        safe = [stamp for stamp, c in seen.commands if stamp > last_answers[0] and is_safe(c)]
        return bool(safe) and seen.commands[-1][0] > max(safe[0] + 0.2e9, last_answers[0] + 1.0e9)

    # sample_max_age_s 0, as in every sim setup of config/setups.yaml: the sim node stamps
    # plant time, and a loaded CI host's sim, behind its schedule, stamped its samples over
    # 20 ms old; the controller refused every one (stale_sample) and never took control.
    # What this test is about is the sensor timeout.
    with NodeProcess("sim_node") as sim, NodeProcess(
            "controller_node", params_file="config/controller.yaml",
            params={"scenario": "scenario_pressure.yaml", "sensor_timeout_s": TIMEOUT_S,
                    "sample_max_age_s": 0.0, "diagnostics_period_s": 0.2}) as ctrl:
        # until the controller has taken control (its start-up can outlast the sim's 2000
        # samples in a loaded run: seen once, "never took control" at that point)
        assert spin_until(ros_node, lambda: seen.controller_diagnostics and int(
            seen.controller_diagnostics[-1].get("sensor_messages", 0)) > 2000 and any(
            not is_safe(c) for _, c in seen.commands[-100:]), timeout=60.0, events=True), \
            ("the controller never took control", sim.output, ctrl.output)
        sim.process.send_signal(signal.SIGKILL)
        sim.process.wait(timeout=10)
        killed_at.append(len(seen.controller_diagnostics))
        # until this process has caught up (a loaded run's recorder lags by seconds)
        assert spin_until(ros_node, safe_after_last_answer, timeout=30.0, events=True), (
            "no safe state after the kill", seen.controller_diagnostics[-2:], len(seen.commands))
        assert ctrl.alive(), ctrl.output
    last_answer = last_answers[0]
    after = [c for stamp, c in seen.commands if stamp > last_answer]
    span = (seen.commands[-1][0] - last_answer) * 1e-9
    assert len(after) > 100, f"the controller published {len(after)} commands in the {span:.3f} s after the sim died"
    # without samples its timer stands in at the full 1 kHz (by the commands' stamps; the
    # stand-in used to skip every other tick: 2 ms). The median interval, not the mean rate:
    # stalls of this VM lengthen a few intervals (a slow CI run: 664 Hz on average)
    after_stamps = sorted(stamp for stamp, _c in seen.commands if stamp > last_answer)
    interval = float(np.median(np.diff(after_stamps))) * 1e-9
    d0, d1 = seen.controller_diagnostics[-2:]  # (the controller's own count, for the failure message)
    rate = (int(d1["cycles"]) - int(d0["cycles"])) / ((d1["stamp_ns"] - d0["stamp_ns"]) * 1e-9)
    assert interval <= 1.5 * PERIOD_S, (f"stand-in commands every {interval * 1e3:.2f} ms (median of those received; "
                                        f"the controller's cycle count: {rate:.0f} Hz)")
    first_safe = next(i for i, c in enumerate(after) if is_safe(c))
    assert first_safe <= round(TIMEOUT_S / PERIOD_S) + 3, f"safe state only after {first_safe} cycles"
    assert all(is_safe(c) for c in after[first_safe:])
    safe_stamp = [stamp for stamp, c in seen.commands if stamp > last_answer and is_safe(c)][0]
    # and in wall time: normally ~20 ms here; once, in a full-suite run, 1.04 s (a stall of the
    # whole controller process on this VM), so the bound only catches a controller that hangs
    assert (safe_stamp - last_answer) * 1e-9 < TIMEOUT_S + 2.0
    assert any("safe state" in message for message, _ in seen.diagnostics[-3:]), seen.diagnostics[-3:]
    commands = np.array([[c[k] for k in sorted(c)] for _, c in seen.commands])
    assert np.all(np.isfinite(commands))


def test_controller_rejects_nan_and_out_of_range_sensor_values(ros_node):
    # the samples come from their own process on SCHED_FIFO (sample_source.py), the phase
    # times from its clock: published from this process's executor beside the recorder,
    # a loaded CI run sent ~400 of 2000 samples, and the controller rightly went safe
    seen = Recorder(ros_node, sensors=False)
    source = subprocess.Popen([sys.executable, str(Path(__file__).with_name("sample_source.py"))],
                              cwd=Path(__file__).parent.parent, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env={**os.environ, "HIL_RT_PRIORITY": "60"})
    try:
        with NodeProcess("controller_node", params_file="config/controller.yaml", env={"HIL_RT_PRIORITY": "50"},
                         params={"sensor_timeout_s": TIMEOUT_S, "diagnostics_period_s": 0.2}) as ctrl:
            assert spin_until(ros_node, lambda: any(not is_safe(c) for _, c in seen.commands[-100:]), 60.0, events=True), ctrl.output
            source.stdin.write("bad\n")
            source.stdin.flush()
            # NaN for 0.5 s, out of range for 0.5 s, good for 1 s; then the source ends
            assert spin_until(ros_node, lambda: source.poll() is not None, 30.0, events=True), "the sample source did not finish"
            phases = json.loads(source.stdout.read().strip().splitlines()[-1])
            # until this process has caught up with the commands and diagnostics of the run
            spin_until(ros_node, lambda: seen.commands and seen.commands[-1][0] > phases["end"] and any(
                int(d.get("sensor_messages", 0)) > 0 and int(d.get("rejected_out_of_range", 0)) > 100
                for d in seen.controller_diagnostics[-1:]), timeout=30.0, events=True)
            assert ctrl.alive(), ctrl.output
    finally:
        if source.poll() is None:
            source.kill()
        source.wait(timeout=10)
    assert source.returncode == 0, source.stderr.read()
    counts = seen.controller_diagnostics[-1]
    # ~500 each at 1 kHz
    assert int(counts.get("rejected_not_finite", 0)) > 100, counts
    assert int(counts.get("rejected_out_of_range", 0)) > 100, counts
    assert all(math.isfinite(v) for _, c in seen.commands for v in c.values())
    bad = [c for stamp, c in seen.commands if phases["nan"] <= stamp < phases["good_again"]]
    good = [c for stamp, c in seen.commands if phases["good_again"] + 0.1e9 <= stamp < phases["end"]]
    assert bad and good, (len(bad), len(good), len(seen.commands))
    # only bad samples for 1 s: the controller went safe, and came back when good ones returned
    assert any(is_safe(c) for c in bad), (len(bad), [c["valve_voltage"] for c in bad[::50]])
    assert not is_safe(good[-1])


def test_samples_delivered_late_are_refused_by_their_stamps(ros_node):
    """Samples that arrive at 1 kHz, valid, but stamped 60 ms before they came (a queue that
    held them: the sensor timeout, which judges arrival, never fires) are refused as
    ``stale_sample`` against the default ``sample_max_age_s`` of 20 ms: the controller
    commands only the safe state and asks nothing armed; once the stamps are fresh, it
    controls."""
    from std_msgs.msg import String

    seen = Recorder(ros_node, sensors=False)
    arms: list[str] = []
    ros_node.create_subscription(String, "/hydraulics/arm", lambda m: arms.append(m.data), 10)
    source = subprocess.Popen([sys.executable, str(Path(__file__).with_name("sample_source.py"))],
                              cwd=Path(__file__).parent.parent, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True,
                              env={**os.environ, "HIL_RT_PRIORITY": "60", "SAMPLE_AGE_S": "0.06"})
    try:
        with NodeProcess("controller_node", params_file="config/controller.yaml", env={"HIL_RT_PRIORITY": "50"},
                         params={"diagnostics_period_s": 0.2}) as ctrl:
            assert spin_until(ros_node, lambda: len(seen.commands) >= 2000 and any(
                int(d.get("rejected_stale_sample", 0)) > 1000 for d in seen.controller_diagnostics[-1:]),
                60.0, events=True), (ctrl.output, seen.controller_diagnostics[-1:])
            assert all(is_safe(c) for _, c in seen.commands), [c for _, c in seen.commands if not is_safe(c)][:1]
            assert "arm" not in arms, arms
            assert int(seen.controller_diagnostics[-1].get("sensor_messages", 0)) > 1000   # they did come
            waited = len(seen.commands)
            source.stdin.write("age 0\n")
            source.stdin.flush()
            assert spin_until(ros_node, lambda: any(not is_safe(c) for _, c in seen.commands[waited:]), 60.0,
                              events=True), ctrl.output
            assert spin_until(ros_node, lambda: "arm" in arms, 10.0, events=True), arms
    finally:
        source.stdin.close()
        source.wait(timeout=10)


def test_a_real_time_controller_waits_in_the_safe_state_for_its_readers(ros_node):
    """``start_subscribers:=2`` (the bridge and the recorder of a hil setup): with valid
    samples coming but only one reader of its commands (this test's), the controller takes
    no sample, commands only the safe state and asks nothing armed; once a second reader
    subscribes, and a second reader of the sensors, it says "control starts:" and controls (a rig that runs free is then at rest
    when the recorder's bag begins, and the bag holds the loop's start)."""
    from std_msgs.msg import String

    seen = Recorder(ros_node, sensors=False)
    arms: list[str] = []
    ros_node.create_subscription(String, "/hydraulics/arm", lambda m: arms.append(m.data), 10)
    source = subprocess.Popen([sys.executable, str(Path(__file__).with_name("sample_source.py"))],
                              cwd=Path(__file__).parent.parent, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env={**os.environ, "HIL_RT_PRIORITY": "60"})
    try:
        with NodeProcess("controller_node", params_file="config/controller.yaml", env={"HIL_RT_PRIORITY": "50"},
                         params={"start_subscribers": 2, "start_sensor_subscribers": 2, "start_wait_s": 600.0}) as ctrl:
            # 2000 commands (2 s at 1 kHz) with the samples coming and one reader: all safe
            assert spin_until(ros_node, lambda: len(seen.commands) >= 2000, 60.0, events=True), ctrl.output
            assert all(is_safe(c) for _, c in seen.commands), [c for _, c in seen.commands if not is_safe(c)][:1]
            assert "control starts" not in ctrl.output and "arm" not in arms, (ctrl.output, arms)
            # a second reader of the commands, but the sensors' only reader is the controller itself
            ros_node.create_subscription(JointState, "/hydraulics/command", lambda _m: None, SIGNAL_QOS)
            assert spin_until(ros_node, lambda: "(2 and 1 matched so far" in ctrl.output, 30.0, events=True), ctrl.output
            waited = len(seen.commands)
            spin_until(ros_node, lambda: len(seen.commands) >= waited + 500, 30.0, events=True)
            assert all(is_safe(c) for _, c in seen.commands), [c for _, c in seen.commands if not is_safe(c)][:1]
            waited = len(seen.commands)
            ros_node.create_subscription(JointState, "/hydraulics/sensors", lambda _m: None, SIGNAL_QOS)
            assert spin_until(ros_node, lambda: any(not is_safe(c) for _, c in seen.commands[waited:]), 60.0,
                              events=True), ctrl.output
            assert spin_until(ros_node, lambda: "control starts: 2 readers of the commands, 2 of the sensors"
                              in ctrl.output, 10.0, events=True), ctrl.output
            # the request is on its own topic: it may be taken after the first command in control
            assert spin_until(ros_node, lambda: "arm" in arms, 10.0, events=True), (
                "the controller never asked the plant side to arm once it controlled", arms)
    finally:
        source.stdin.close()
        source.wait(timeout=10)
