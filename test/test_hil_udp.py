"""Hardware-in-the-loop without hardware, across processes: virtual rig <-CAN->
bridge node <-DDS-> controller node, over python-can's udp_multicast bus inside
the private network namespace (the kernel here has no CAN; the SocketCAN path is
issue 5's VM test)."""
from __future__ import annotations

import signal

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from hydraulics_hil.bag import read_raw
from hydraulics_hil.ros import DIAGNOSTIC_QOS, REQUEST_QOS, SIGNAL_QOS

from nodes import NodeProcess, spin_until

GROUP = "239.74.163.7"
RECOVERY_S = 2.0   # from the safe state back to the set point (drive and pressure), with margin [s]
REPORT_S = 0.5     # the bridge's diagnostics period (0.25 s) with margin [s]
BUS = {"interface": "udp_multicast", "channel": GROUP}
# every watchdog of the loop at 0.1 s, above the ~50 ms this kernel holds a SCHED_FIFO task
# off while normal tasks starve (tools/rt_stall_probe.py): at the nodes' own 20-50 ms the loop
# latched faults by itself beside two busy processes (23 per minute, ./hil bench faults
# --scenarios bridge_quiet), and no 2 s window free of them came
TIMEOUT_S = 0.1



@pytest.mark.slow
def test_pressure_control_through_can_and_the_rig_heartbeat(ros_node, tmp_path):
    # one phase held throughout: the shipped scenario steps the load valve 4 s after the
    # controller starts, and whether that disturbance fell before or inside the window
    # checked below depended on start-up timing (this process's discovery vs the
    # controller's first sample: 1.3-1.8 s, measured)
    scenario = tmp_path / "scenario_80bar.yaml"
    scenario.write_text("phases:\n  - {duration_s: 60.0, pressure_setpoint: 8.0e6, load_valve_opening: 0.4, "
                        "drive_speed_setpoint: 157.08}\n")
    diagnostics: list[tuple[str, dict[str, str]]] = []
    # the sensor stream as received, decoded in batches by the check below: a per-message
    # decode in this (normally scheduled) process fell behind the 1 kHz stream on this VM
    # and kept ~1 sample in 7 (the writer's history of 500 overwritten)
    raw_samples: list[bytes] = []
    stamps: list[float] = []       # bridge receive stamps of the samples [s]
    pressure: list[float] = []     # pump pressure [Pa]
    # bridge reports of a safe-state episode since its previous report: the rig's heartbeat
    # lost or a stale command (safe frames sent), or the rig's own command timeout (its
    # safe-state entries) -- a stall of a loop process on this 2-core VM, not the loop's
    # control, took the pressure away (ci: a rig safe entry while the link was up, 5 heartbeat
    # losses by then, 33 bar inside the window; the message, every 0.25 s, had missed it)
    episodes: list[float] = []     # report stamps [s]
    counters = ("heartbeat_losses", "safe_frames_sent", "rig_safe_entries")
    previous: dict[str, int] = {}
    # a fault the bridge latched (such a stall trips its 20 ms command timeout at times, see
    # `./hil bench faults --scenarios bridge_quiet`) holds the safe state until a reset: the
    # test resets it, as the rig's operator would, and the episode keeps the window away
    reset = ros_node.create_publisher(Empty, "/hydraulics/reset", REQUEST_QOS)
    resets: list[float] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if "bridge" in s.name:
                values = {kv.key: kv.value for kv in s.values}
                diagnostics.append((s.message, values))
                now = {k: int(values[k]) for k in counters}
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                if any(now[k] > previous.get(k, 0) for k in counters) or values["rig_state"] != "2" \
                        or values.get("arm_state") != "armed":
                    episodes.append(stamp)
                if values.get("arm_state") == "fault" and (not resets or stamp - resets[-1] > 0.5):
                    resets.append(stamp)
                    reset.publish(Empty())
                previous.update(now)

    window: list[float] = []       # the checked window's start [s], once found
    reached: list[float] = []      # stamp of the first sample at 90 % of the set point [s]

    def settled() -> bool:
        """A 2 s window of samples that begins RECOVERY_S after the pump first reached 90 %
        of the set point (the loop has taken the rig from its safe state; start-up and
        discovery take seconds in a loaded CI run) and RECOVERY_S after any safe-state
        episode, and ends REPORT_S before the next one (an episode happened up to a report
        period before its report)."""
        for raw in raw_samples[len(stamps):]:
            msg = deserialize_message(raw, JointState)
            stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            pressure.append(msg.position[list(msg.name).index("pump_pressure")])
            if not reached and pressure[-1] > 0.9 * 8.0e6:
                reached.append(stamps[-1])
        if not reached:
            return False
        start = reached[0] + RECOVERY_S
        while blocking := [r for r in episodes if start - RECOVERY_S < r <= start + 2.0 + REPORT_S]:
            start = max(blocking) + RECOVERY_S
        if stamps[-1] < start + 2.0 + REPORT_S:
            return False
        window.append(start)
        return True

    ros_node.create_subscription(JointState, "/hydraulics/sensors", raw_samples.append, SIGNAL_QOS, raw=True)
    ros_node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, DIAGNOSTIC_QOS)
    # what this process receives tells when the loop has settled (a loaded host starves it of
    # samples: it may see a fraction of them); the window is judged on what the bridge
    # published, recorded by the recorder, which loses none
    bag = tmp_path / "hil"
    # the recorder on SCHED_FIFO at the loop's priority (as `./hil launch --realtime 50` runs
    # it): on normal scheduling, beside the FIFO loop and two busy processes, its bag held
    # 9.6 s of the run (a fresh-clone run of issue 22); 10 below the loop, a third of it
    recorder = NodeProcess("recorder", params={"output": str(bag)}, env={"HIL_RT_PRIORITY": "50"})
    recorder.wait_for("recording ")
    # the three loop processes on SCHED_FIFO, as on a test bench (`./hil launch hil-virtual
    # --realtime 50`; CI runs as root): on normal scheduling a loaded CI run made this
    # 1 kHz loop of Python processes hunt by 7-11 MPa for seconds, this test's own
    # subscriber and the rest of the machine competing with it
    try:
        rt = {"HIL_RT_PRIORITY": "50"}
        with NodeProcess("virtual_rig", "--interface", "udp_multicast", "--channel", GROUP,
                            "--command-timeout", str(TIMEOUT_S), "--host-timeout", str(TIMEOUT_S), env=rt) as rig, \
                NodeProcess("can_bridge", env=rt, params={**BUS, "diagnostics_period_s": 0.25, "cycle_window_s": 0.02,
                                                   "command_timeout_s": TIMEOUT_S,
                                                   "heartbeat_timeout_s": TIMEOUT_S}) as bridge, \
                NodeProcess("controller_node", params_file="config/controller.yaml", env=rt,
                            # the rig's valve amplifier dithers (virtual_rig --dither 5): none over the bus
                            params={"scenario": str(scenario), "sensor_timeout_s": TIMEOUT_S,
                                    "dither_amplitude_v": 0.0}) as ctrl:
            assert spin_until(ros_node, settled, timeout=180.0, events=True), (
                len(stamps), stamps[-1:], reached, episodes, f"{len(resets)} resets", rig.output,
                bridge.output, ctrl.output)
            rig.process.send_signal(signal.SIGKILL)
            rig.process.wait(timeout=10)
            killed_at = len(diagnostics)  # (before the rig came up, the bridge reported it lost too)
            assert spin_until(ros_node, lambda: any("heartbeat lost" in m for m, _ in diagnostics[killed_at:]),
                              timeout=5.0, events=True), diagnostics[-2:]
            assert bridge.alive() and ctrl.alive()
    finally:
        code = recorder.stop()
    assert code == 0, recorder.output
    recorded = [deserialize_message(raw, JointState) for _topic, _type, _t, raw in read_raw(bag, ["/hydraulics/sensors"])]
    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in recorded])
    column = list(recorded[0].name).index("pump_pressure")
    checked = np.array([m.position[column] for m in recorded])[(t >= window[0]) & (t < window[0] + 2.0)]
    # The controller holds the rig's pump at the 80 bar set point through the CAN link, in
    # real time. (Before the virtual rig drained its socket fully, its commands arrived
    # ~170 ms late on udp_multicast and this loop hunted by +-20 bar and more.) Short
    # stalls of this 2-core VM still kick it at times (one run: 15 % of a 2 s window beyond
    # 3 bar after a stall): the band is on 75 % of the samples.
    # on failure: the bridge's view in order (rig state changes, safe frames, heartbeat losses)
    story = [(m, v.get("rig_state"), v.get("safe_frames_sent"), v.get("heartbeat_losses"), v.get("rig_safe_entries"),
              v.get("samples"), v.get("status_gap_max_ms"))
             for i, (m, v) in enumerate(diagnostics)
             if i == 0 or (m, v.get("rig_state")) != (diagnostics[i - 1][0], diagnostics[i - 1][1].get("rig_state"))]
    # the bridge published most of the window's 2000 rig cycles as samples
    assert checked.size > 1000, (checked.size, story)
    assert abs(np.median(checked) - 8.0e6) < 1.5e5, (np.percentile(checked, [5, 50, 95]), story)
    assert np.percentile(np.abs(checked - 8.0e6), 75) < 3.0e5, (np.percentile(checked, [5, 25, 50, 75, 95]), story)
    up = [v for m, v in diagnostics if m == "rig link up"]
    assert up and int(up[-1]["samples"]) > 3000
    lost = [v for m, v in diagnostics[killed_at:] if "heartbeat lost" in m][-1]
    assert int(lost["heartbeat_losses"]) >= 1 and int(lost["safe_frames_sent"]) > 0
