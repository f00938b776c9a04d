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
from sensor_msgs.msg import JointState

from hydraulics_hil.ros import DIAGNOSTIC_QOS, SIGNAL_QOS

from nodes import NodeProcess, spin_until

GROUP = "239.74.163.7"
BUS = {"interface": "udp_multicast", "channel": GROUP}



def test_pressure_control_through_can_and_the_rig_heartbeat(ros_node, tmp_path):
    # one phase held throughout: the shipped scenario steps the load valve 4 s after the
    # controller starts, and whether that disturbance fell before or inside the window
    # checked below depended on start-up timing (this process's discovery vs the
    # controller's first sample: 1.3-1.8 s, measured)
    scenario = tmp_path / "scenario_80bar.yaml"
    scenario.write_text("phases:\n  - {duration_s: 60.0, pressure_setpoint: 8.0e6, load_valve_opening: 0.4, "
                        "drive_speed_setpoint: 157.08}\n")
    samples: list[dict[str, float]] = []
    diagnostics: list[tuple[str, dict[str, str]]] = []
    # the index of the first sample at 90 % of the set point: the loop has taken the rig from
    # its safe state (counting from the controller's first enabled command was not enough: in
    # one CI run the rig still sat at 0 bar 2 s later, the bridge not yet matched to the
    # controller's command topic)
    reached: list[int] = []

    def on_sample(msg: JointState) -> None:
        samples.append(dict(zip(msg.name, msg.position)))
        if not reached and samples[-1].get("pump_pressure", 0.0) > 0.9 * 8.0e6:
            reached.append(len(samples))

    # samples received when the bridge reported the rig's heartbeat lost (it then sends the
    # safe state: a stall of the rig process, not the loop's control, took the pressure away)
    losses: list[int] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if "bridge" in s.name:
                diagnostics.append((s.message, {kv.key: kv.value for kv in s.values}))
                if "heartbeat lost" in s.message:
                    losses.append(len(samples))

    def settled() -> bool:
        """4 s of samples after the pump first reached 90 % of the set point and after the
        last heartbeat loss since (a ci run on a slow VM: a stall lost the heartbeat inside
        the checked window, the rig went safe and the window began at 39 bar)."""
        if not reached:
            return False
        start = max([reached[0]] + [i for i in losses if i > reached[0]])
        return len(samples) > start + 4000

    ros_node.create_subscription(JointState, "/hydraulics/sensors", on_sample, SIGNAL_QOS)
    ros_node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, DIAGNOSTIC_QOS)
    # the three loop processes on SCHED_FIFO, as on a test bench (`./hil launch hil-virtual
    # --realtime 50`; CI runs as root): on normal scheduling a loaded CI run made this
    # 1 kHz loop of Python processes hunt by 7-11 MPa for seconds, this test's own
    # subscriber and the rest of the machine competing with it
    rt = {"HIL_RT_PRIORITY": "50"}
    with NodeProcess("virtual_rig", "--interface", "udp_multicast", "--channel", GROUP, env=rt) as rig, \
            NodeProcess("can_bridge", env=rt, params={**BUS, "diagnostics_period_s": 0.25,
                                               "cycle_window_s": 0.02}) as bridge, \
            NodeProcess("controller_node", params_file="config/controller.yaml", env=rt,
                        # the rig's valve amplifier dithers (virtual_rig --dither 5): none over the bus
                        params={"scenario": str(scenario), "sensor_timeout_s": 0.05,
                                "dither_amplitude_v": 0.0}) as ctrl:
        # 4 s of samples after the pump first reached 90 % of the set point (start-up and
        # discovery take seconds in a loaded CI run), the last 2 s of them checked
        assert spin_until(ros_node, settled, timeout=90.0), (reached, losses, len(samples), rig.output,
                                                              bridge.output, ctrl.output)
        pressure = np.array([s["pump_pressure"] for s in samples[-2000:]])
        rig.process.send_signal(signal.SIGKILL)
        rig.process.wait(timeout=10)
        killed_at = len(diagnostics)  # (before the rig came up, the bridge reported it lost too)
        assert spin_until(ros_node, lambda: any("heartbeat lost" in m for m, _ in diagnostics[killed_at:]),
                          timeout=5.0), diagnostics[-2:]
        assert bridge.alive() and ctrl.alive()
    # The controller holds the rig's pump at the 80 bar set point through the CAN link, in
    # real time. (Before the virtual rig drained its socket fully, its commands arrived
    # ~170 ms late on udp_multicast and this loop hunted by +-20 bar and more.) Short
    # stalls of this 2-core VM still kick it at times (one run: 15 % of a 2 s window beyond
    # 3 bar after a stall): the band is on 75 % of the samples.
    # on failure: the bridge's view in order (rig state changes, safe frames, heartbeat losses)
    story = [(m, v.get("rig_state"), v.get("safe_frames_sent"), v.get("heartbeat_losses"), v.get("samples"),
              v.get("status_gap_max_ms"))
             for i, (m, v) in enumerate(diagnostics)
             if i == 0 or (m, v.get("rig_state")) != (diagnostics[i - 1][0], diagnostics[i - 1][1].get("rig_state"))]
    assert abs(np.median(pressure) - 8.0e6) < 1.5e5, (np.percentile(pressure, [5, 50, 95]), reached, story)
    assert np.percentile(np.abs(pressure - 8.0e6), 75) < 3.0e5, (np.percentile(pressure, [5, 25, 50, 75, 95]), story)
    up = [v for m, v in diagnostics if m == "rig link up"]
    assert up and int(up[-1]["samples"]) > 3000
    lost = [v for m, v in diagnostics[killed_at:] if "heartbeat lost" in m][-1]
    assert int(lost["heartbeat_losses"]) >= 1 and int(lost["safe_frames_sent"]) > 0
