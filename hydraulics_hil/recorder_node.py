"""Recorder node: writes the project's topics to a rosbag2 bag (MCAP by default),
raw CDR bytes as received, stamped with the receive time. Refuses to overwrite
an existing bag. SIGINT/SIGTERM close the bag completely."""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hydraulics_hil.bag import BagWriter
from hydraulics_hil.ros import DIAGNOSTIC_QOS, SIGNAL_QOS, declare_parameters, run_node
from hydraulics_hil.signals import load_signal_table

PARAMETERS = {
    "output": ("", "bag directory to create (default: recording_<date>_<time>)"),
    "storage": ("mcap", "mcap or sqlite3"),
}
TYPES = {JointState: "sensor_msgs/msg/JointState", DiagnosticArray: "diagnostic_msgs/msg/DiagnosticArray",
         Clock: "rosgraph_msgs/msg/Clock"}


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("hydraulics_recorder")
        cfg = declare_parameters(self, PARAMETERS)
        table = load_signal_table()
        output = str(cfg["output"]) or time.strftime("recording_%Y%m%d_%H%M%S")
        self.bag = BagWriter(output, str(cfg["storage"]))
        self.bag.writer.open()
        topics = {table.topics["sensors"]: JointState, table.topics["command"]: JointState,
                  table.topics["setpoint"]: JointState, "/diagnostics": DiagnosticArray, "/clock": Clock}
        for topic, msg_type in topics.items():
            self.bag.add_topic(topic, TYPES[msg_type])
            qos = DIAGNOSTIC_QOS if msg_type is DiagnosticArray else SIGNAL_QOS
            self.create_subscription(msg_type, topic, self._writer(topic), qos, raw=True)
        self.get_logger().info(f"recording {sorted(topics)} to {output} ({cfg['storage']})")

    def _writer(self, topic: str):
        def write(raw: bytes) -> None:
            self.bag.write(topic, time.time_ns(), raw)
        return write

    def destroy_node(self) -> None:
        self.bag.close()
        self.get_logger().info(f"bag {self.bag.path} closed: {self.bag.count} messages")
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
