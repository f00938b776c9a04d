"""CAN bridge node: rig sensor frames -> sensor topic, command topic -> rig command frames.

The ROS adapter of :class:`hydraulics_can.bridge.Bridge` (which holds the bus loop and
every safety decision; read its docstring). This node adds the topics: each complete
sample is published at once, stamped with the kernel receive time of its last frame; the
command topic is read for its newest message only (depth 1) and taken whole or refused
by stamp age (:class:`hydraulics_hil.ros.CommandGuard`); the arm and reset topics and the
check of who publishes on the command and arm topics (only ``authorised_controller`` may:
an unauthorised publisher while armed latches the safe state); a 1 ms timer for the
bridge's tick; and ``/diagnostics``, also published at once on every arm-state change.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState

from hydraulics_can.bridge import Bridge
from hydraulics_can.protocol import RigProtocol
from hydraulics_hil.ros import (DIAGNOSTIC_QOS, LATEST_QOS, PUBLISH_QOS, CommandGuard, SignalPublisher,
                                Throttle, declare_parameters, diagnostic_array, run_node)
from hydraulics_hil.signals import CYCLE, load_signal_table

PARAMETERS = {
    "interface": ("socketcan", "python-can interface: socketcan, udp_multicast, virtual, ..."),
    "channel": ("vcan0", "CAN channel (e.g. vcan0, can0, or a multicast group for udp_multicast)"),
    "bitrate": (1000000, "bit rate [bit/s] (where the interface sets it)"),
    "rate_hz": (1000.0, "bridge cycle and command frame rate [Hz]"),
    "heartbeat_timeout_s": (0.05, "rig status older than this: rig lost, only the safe state is sent [s]"),
    "cycle_window_s": (0.001, "a sensor cycle's frames arrive within this time of its first (kernel stamps), "
                               "else it is rejected as incomplete: lost frames must not join two cycles [s]; 0: off"),
    "command_timeout_s": (0.02, "no valid command for this long while armed: the safe state, latched until a "
                                "reset [s, wall clock]; a command older than this by its stamp is refused"),
    "authorised_controller": ("/hydraulics_controller", "the only node (fully qualified name) that may command "
                                                         "and arm; any other publisher on the command or arm topic "
                                                         "is refused and reported"),
    "heartbeat_period_s": (0.01, "period of the host heartbeat frame to the rig [s]"),
    "diagnostics_period_s": (1.0, "period of /diagnostics [s]"),
    "dbc": ("ep_bench/rig.dbc", "DBC file of the rig protocol (a plant's own: e.g. fixed_pump_line/rig.dbc)"),
    "signals": ("ep_bench/signals.yaml", "signal table of the rig (with the DBC: e.g. fixed_pump_line/signals.yaml)"),
}


class BridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("hydraulics_can_bridge")
        self.throttle = Throttle(1.0)   # log lines on the command path (see Throttle)
        self.cfg = declare_parameters(self, PARAMETERS)
        self.table = load_signal_table(str(self.cfg["signals"]))
        self.bridge = Bridge(
            RigProtocol(str(self.cfg["dbc"]), self.table), interface=str(self.cfg["interface"]),
            channel=str(self.cfg["channel"]), bitrate=int(self.cfg["bitrate"]), rate_hz=float(self.cfg["rate_hz"]),
            heartbeat_timeout_s=float(self.cfg["heartbeat_timeout_s"]),
            cycle_window_s=float(self.cfg["cycle_window_s"]) or None,
            command_timeout_s=float(self.cfg["command_timeout_s"]),
            heartbeat_period_s=float(self.cfg["heartbeat_period_s"]), on_sample=self.on_sample, log=self.log)
        # the sensors on the bus, and the rig's cycle count where the table has it
        names = (*self.bridge.protocol.sensor_signal_names, *((CYCLE,) if CYCLE in self.table.names("sensor") else ()))
        self.publisher = SignalPublisher(self, self.table.topics["sensors"], names, PUBLISH_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTIC_QOS)
        self.guard = CommandGuard(self, self.table, self.bridge.gate, self.bridge.arming,
                                  str(self.cfg["authorised_controller"]), self.on_diagnostics, time.monotonic,
                                  refusal=self.bridge.rig_refusal, on_reset=self.bridge.on_reset)
        self.bridge.on_fault = self.guard.fault   # (logs and reports at once)
        # newest command only: when this node falls behind, a backlog of commands would
        # reach the rig late
        self.guard.subscribe_commands(self.on_command, LATEST_QOS)
        self.create_timer(self.bridge.period, self.bridge.tick)
        self.create_timer(float(self.cfg["diagnostics_period_s"]), self.on_diagnostics)
        self.bridge.connect()

    def log(self, level: str, message: str, throttle_s: float) -> None:
        write = self.get_logger().error if level == "error" else self.get_logger().info
        if throttle_s:
            write(message, throttle_duration_sec=throttle_s)
        else:
            write(message)

    def on_sample(self, stamp: float, values: dict[str, float]) -> None:
        self.publisher.publish([values[n] for n in self.publisher.names], Time(nanoseconds=int(stamp * 1e9)).to_msg())

    def on_command(self, msg: JointState) -> None:
        with self.bridge.lock:
            reason = self.guard.on_command(msg)
        if reason:
            if reason != "unauthorised_publisher" and self.throttle("refused"):   # (the guard names the writer once)
                self.get_logger().warning(f"command refused ({reason})")
        else:
            self.bridge.request_command()  # at once

    def on_diagnostics(self) -> None:
        level, message, values = self.bridge.report()
        values.update(self.guard.summary())
        if self.guard.intruders:
            level = "error"
            message += f"; unauthorised publishers: {', '.join(self.guard.intruders)}"
        self.diagnostics.publish(diagnostic_array(self, "hydraulics_can: bridge", level, message, values))

    def destroy_node(self) -> None:
        self.bridge.close()
        super().destroy_node()


# DDS over UDP only, not Fast DDS's shared memory: a write to the shared-memory port of a
# reader whose process is stopped (SIGSTOP, a debugger, the host freezing it) can wait up
# to the port's 1 s health check, and rclpy's publish holds the GIL meanwhile, so the bus
# thread sent no frame at all. The rig must get its safe frames whatever a subscriber does.
DDS_TRANSPORTS = "UDPv4"


def main(args: list[str] | None = None) -> int:
    return run_node(BridgeNode, __doc__.strip().splitlines()[0], PARAMETERS, args, transports=DDS_TRANSPORTS)


if __name__ == "__main__":
    raise SystemExit(main())
