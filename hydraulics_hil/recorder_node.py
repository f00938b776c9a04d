"""Recorder node: writes the project's topics to a rosbag2 bag (MCAP by default),
raw CDR bytes as received, stamped with the receive time. Refuses to overwrite
an existing bag. SIGINT/SIGTERM close the bag completely. With ``split_duration_s``
(default 5 s) or ``split_size_mb`` the recording is a directory of complete bags
(``part_0000`` ...), each closed when full: after a SIGKILL everything but the part
being written is readable, so at most ``split_duration_s`` of data are lost.
``split_duration_s:=0.0`` (and no size) writes one bag, as ``ros2 bag record``."""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hydraulics_hil.bag import BagWriter, SplitBagWriter
from hydraulics_hil.ros import DIAGNOSTIC_QOS, SIGNAL_QOS, declare_parameters, run_node
from hydraulics_hil.signals import load_signal_table

PARAMETERS = {
    "output": ("", "bag directory to create (default: recording_<date>_<time>)"),
    "storage": ("mcap", "mcap or sqlite3"),
    "split_duration_s": (5.0, "start a new part after this much time [s] (0: no split by time)"),
    "split_size_mb": (0.0, "start a new part after this much payload [MB] (0: no split by size)"),
}
TYPES = {JointState: "sensor_msgs/msg/JointState", DiagnosticArray: "diagnostic_msgs/msg/DiagnosticArray",
         Clock: "rosgraph_msgs/msg/Clock"}


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("hydraulics_recorder")
        cfg = declare_parameters(self, PARAMETERS)
        table = load_signal_table()
        output = str(cfg["output"]) or time.strftime("recording_%Y%m%d_%H%M%S")
        duration, size = float(cfg["split_duration_s"]), float(cfg["split_size_mb"])
        if duration > 0 or size > 0:
            self.bag = SplitBagWriter(output, str(cfg["storage"]), duration, int(size * 1e6))
        else:
            self.bag = BagWriter(output, str(cfg["storage"]))
            self.bag.writer.open()
        topics = {table.topics["sensors"]: JointState, table.topics["command"]: JointState,
                  table.topics["setpoint"]: JointState, "/diagnostics": DiagnosticArray, "/clock": Clock}
        for topic, msg_type in topics.items():
            self.bag.add_topic(topic, TYPES[msg_type])
            qos = DIAGNOSTIC_QOS if msg_type is DiagnosticArray else SIGNAL_QOS
            self.create_subscription(msg_type, topic, self._writer(topic), qos, raw=True)
        split = f", a new part every {duration:g} s" if duration > 0 else ""
        split += f", a new part every {size:g} MB" if size > 0 else ""
        self.get_logger().info(f"recording {sorted(topics)} to {output} ({cfg['storage']}{split})")

    def _writer(self, topic: str):
        def write(raw: bytes) -> None:
            self.bag.write(topic, time.time_ns(), raw)
        return write

    def destroy_node(self) -> None:
        self.bag.close()
        parts = f" in {self.bag.parts} parts" if isinstance(self.bag, SplitBagWriter) else ""
        self.get_logger().info(f"bag {self.bag.path} closed: {self.bag.count} messages{parts}")
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
