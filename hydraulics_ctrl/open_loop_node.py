"""Open-loop node: a plant's identification scenario as its authorised controller.

Waits for the plant's first sensor sample, then publishes one whole command message
per period on the command topic (``hydraulics_ctrl.open_loop``: the plant's
``SCENARIO``, checked against its signal table), stamped at publish, and repeats the
arm request while the scenario runs. At its end it sends the safe command and a disarm
request, says so, and keeps the safe command going until stopped (the launcher's
``--duration``, Ctrl-C). For a plant without a closed-loop controller (the fixed pump
line) this is how it is run, recorded and diagnosed as a rig would be:

    ./hil launch fixed-pump --duration 16

Give the commanded node ``authorised_controller:=/hydraulics_open_loop``.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hydraulics_ctrl.open_loop import OpenLoopCommands
from hydraulics_hil.commands import ARM, ARM_PERIOD_S, DISARM
from hydraulics_hil.ros import (DIAGNOSTIC_QOS, LATEST_QOS, PUBLISH_QOS, REQUEST_QOS, SignalPublisher,
                                declare_parameters, diagnostic_array, run_node)
from hydraulics_hil.signals import load_signal_table

PARAMETERS = {
    "plant": ("fixed_pump_line", "plant whose scenario runs (a name from hydraulics_sim.plants.PLANTS)"),
    "signals": ("", "signal table file; empty: the plant's own"),
    "duration_s": (14.0, "length of the scenario [s]"),
    "seed": (0, "the scenario's random seed"),
    "rate_hz": (1000.0, "command rate [Hz]"),
    "diagnostics_period_s": (1.0, "period of the /diagnostics report [s]"),
}


class OpenLoopNode(Node):
    """Thin adapter over :class:`hydraulics_ctrl.open_loop.OpenLoopCommands`."""

    def __init__(self) -> None:
        super().__init__("hydraulics_open_loop")
        cfg = declare_parameters(self, PARAMETERS)
        from hydraulics_sim.plants import plant_files

        plant = str(cfg["plant"])
        self.table = load_signal_table(str(cfg["signals"]) or plant_files(plant).signals)
        self.period = 1.0 / float(cfg["rate_hz"])
        self.commands = OpenLoopCommands.for_plant(plant, self.table, float(cfg["duration_s"]), self.period,
                                                   int(cfg["seed"]))
        self.publisher = SignalPublisher(self, self.table.topics["command"], self.commands.names, PUBLISH_QOS)
        self.arm_publisher = self.create_publisher(String, self.table.topics["arm"], REQUEST_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTIC_QOS)
        self.create_subscription(JointState, self.table.topics["sensors"], self.on_sensors, LATEST_QOS)
        self.start: float | None = None   # monotonic time of the scenario's row 0
        self.done = False
        self.sent = 0
        self.create_timer(self.period, self.on_tick)
        self.create_timer(ARM_PERIOD_S, self.on_arm_timer)
        self.create_timer(float(cfg["diagnostics_period_s"]), self.on_diagnostics)
        self.get_logger().info(f"{plant}: {self.commands.duration_s:g} s identification scenario "
                               f"(seed {cfg['seed']}) at {cfg['rate_hz']} Hz, from the plant's first sample")

    def on_sensors(self, _msg: JointState) -> None:
        if self.start is None:
            self.start = time.monotonic()
            self.get_logger().info("the plant's first sample: scenario started")

    def on_tick(self) -> None:
        if self.start is None:
            return
        t = time.monotonic() - self.start
        self.publisher.publish(self.commands.at(t), self.get_clock().now().to_msg())
        self.sent += 1
        if not self.done and self.commands.finished(t):
            self.done = True
            self.arm_publisher.publish(String(data=DISARM))
            self.get_logger().info(f"scenario finished after {t:.1f} s ({self.sent} commands): safe command, "
                                   "disarm requested")

    def on_arm_timer(self) -> None:
        if self.start is not None and not self.done:
            self.arm_publisher.publish(String(data=ARM))

    def on_diagnostics(self) -> None:
        state = "waiting for the plant" if self.start is None else "finished" if self.done else "running"
        values = {"state": state, "commands_sent": self.sent, "scenario_s": self.commands.duration_s,
                  "elapsed_s": 0.0 if self.start is None else round(time.monotonic() - self.start, 3)}
        self.diagnostics.publish(diagnostic_array(self, "hydraulics_ctrl: open loop", "ok", state, values))

    def destroy_node(self) -> None:
        self.arm_publisher.publish(String(data=DISARM))
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(OpenLoopNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
