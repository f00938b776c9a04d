"""Recorder node: writes the project's topics to a rosbag2 bag (MCAP by default),
raw CDR bytes as received, stamped with the receive time. Refuses to overwrite
an existing bag. SIGINT/SIGTERM close the bag completely. With ``split_duration_s``
(default 5 s) or ``split_size_mb`` the recording is a directory of complete bags
(``part_0000`` ...), each closed when full: after a SIGKILL everything but the part
being written is readable, so at most ``split_duration_s`` of data are lost.
``split_duration_s:=0.0`` (and no size) writes one bag, as ``ros2 bag record``.

On a stop request the recorder first takes what is still queued for it: until
every topic that was flowing has delivered a message stamped at or after the
stop (every message of our topics starts with a stamp), or nothing came for
``DRAIN_IDLE_S``, at most ``DRAIN_TIMEOUT_S``; then it closes the bag. (Without
it, messages delivered but not yet taken when SIGINT came were lost: a backlog
of a slow host's last stall.)

The executor only takes messages off DDS and queues them; a writer thread writes
them to the bag. A stall of the disk (writeback throttling on a loaded host, a
part being closed) therefore holds the queue in memory, not the DDS reader,
whose history is bounded (``RECORD_QOS``), nor, on SCHED_FIFO, the loop beside it (the
writer runs a level below; a part's close is ~30 ms of CPU): with the writes on the executor, a
1.5 s stall lost a third of a 1 kHz stream, and a ci run lost 50 sensor samples
in ten minutes. A write that fails (disk full) stops the recorder with exit
status 1 and says why; what was written before is in the closed parts."""
from __future__ import annotations

import queue
import struct
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hydraulics_hil.bag import BagWriter, SplitBagWriter
from hydraulics_hil.realtime import lower_thread_priority
from hydraulics_hil.ros import DIAGNOSTIC_QOS, RECORD_QOS, declare_parameters, run_node
from hydraulics_hil.signals import load_signal_table

PARAMETERS = {
    "output": ("", "bag directory to create (default: recording_<date>_<time>)"),
    "storage": ("mcap", "mcap or sqlite3"),
    "split_duration_s": (5.0, "start a new part after this much time [s] (0: no split by time)"),
    "split_size_mb": (0.0, "start a new part after this much payload [MB] (0: no split by size)"),
}
DRAIN_TIMEOUT_S = 2.0   # the longest a stop request waits for the queued messages [s]
DRAIN_IDLE_S = 0.2      # ... or until no message came for this long [s]
ACTIVE_S = 1.0          # a topic with a message in this time before the stop counts as flowing [s]
TEARDOWN_TIMEOUT_S = 60.0  # run_node's limit for writing the backlog and closing the bag [s]
BACKLOG_WARN = 20_000   # messages queued for the disk (~10 s of our streams): say the disk falls behind
TYPES = {JointState: "sensor_msgs/msg/JointState", DiagnosticArray: "diagnostic_msgs/msg/DiagnosticArray",
         Clock: "rosgraph_msgs/msg/Clock"}


class RecorderNode(Node):
    teardown_timeout_s = TEARDOWN_TIMEOUT_S

    def __init__(self, **node_options) -> None:
        super().__init__("hydraulics_recorder", **node_options)
        cfg = declare_parameters(self, PARAMETERS)
        table = load_signal_table()
        output = str(cfg["output"]) or time.strftime("recording_%Y%m%d_%H%M%S")
        duration, size = float(cfg["split_duration_s"]), float(cfg["split_size_mb"])
        self._last_receive_ns: dict[str, int] = {}
        self._stop_ns: int | None = None      # wall-clock time of the stop request, while draining
        self._caught_up: set[str] = set()     # topics with a message stamped at or after it
        if duration > 0 or size > 0:
            self.bag = SplitBagWriter(output, str(cfg["storage"]), duration, int(size * 1e6))
        else:
            self.bag = BagWriter(output, str(cfg["storage"]))
            self.bag.writer.open()
        topics = {table.topics["sensors"]: JointState, table.topics["command"]: JointState,
                  table.topics["setpoint"]: JointState, "/diagnostics": DiagnosticArray, "/clock": Clock}
        for topic, msg_type in topics.items():
            self.bag.add_topic(topic, TYPES[msg_type])
            qos = DIAGNOSTIC_QOS if msg_type is DiagnosticArray else RECORD_QOS
            self.create_subscription(msg_type, topic, self._writer(topic), qos, raw=True)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._queued = self._written = self.max_backlog = 0
        self.failure: str | None = None   # why writing stopped (run_node exits 1 with it)
        self._thread = threading.Thread(target=self._write_queued, name="bag writer", daemon=True)
        self._thread.start()
        self.create_timer(0.5, self._check_writer)
        split = f", a new part every {duration:g} s" if duration > 0 else ""
        split += f", a new part every {size:g} MB" if size > 0 else ""
        self.get_logger().info(f"recording {sorted(topics)} to {output} ({cfg['storage']}{split})")

    def _writer(self, topic: str):
        def write(raw: bytes) -> None:
            now = time.time_ns()
            self._queue.put((topic, now, raw))
            self._queued += 1
            if self._queued - self._written > self.max_backlog:
                self.max_backlog = self._queued - self._written
            self._last_receive_ns[topic] = now
            if self._stop_ns is not None and message_stamp_ns(raw) >= self._stop_ns:
                self._caught_up.add(topic)
        return write

    def _write_queued(self) -> None:
        """The writer thread: the queued messages to the bag, in arrival order, until ``None``;
        on SCHED_FIFO one level below the intake (:func:`lower_thread_priority`)."""
        lower_thread_priority()
        while (item := self._queue.get()) is not None:
            if self.failure is not None:
                continue   # the bag cannot take more; the node is stopping
            try:
                self.bag.write(*item)
            except Exception as error:  # noqa: BLE001 - any failure of the bag: stop and say why
                self.failure = f"writing {self.bag.path} failed after {self.bag.count} messages: " \
                               f"{type(error).__name__}: {error}"
            self._written += 1

    def _check_writer(self) -> None:
        backlog = self._queued - self._written
        if self.failure is not None:
            self.get_logger().error(self.failure)
            self.context.try_shutdown()   # ends the spin loop; run_node exits 1 with the failure
        elif backlog > BACKLOG_WARN:
            self.get_logger().warning(f"{backlog} messages wait for the disk: it is slower than the recorded "
                                      f"streams (held in memory, none dropped)", throttle_duration_sec=5.0)

    def drain_after_stop(self, executor, abort) -> None:
        """Take the messages queued when the stop came (see the module docstring);
        ``abort()`` true (a second SIGINT) ends the wait at once."""
        self._stop_ns = stop = time.time_ns()
        flowing = {t for t, last in self._last_receive_ns.items() if stop - last < ACTIVE_S * 1e9}
        deadline = time.monotonic() + DRAIN_TIMEOUT_S
        while flowing - self._caught_up and not abort():
            if time.monotonic() >= deadline:
                # messages kept coming, none stamped after the stop on these topics
                self.get_logger().warning(
                    f"stopped after {DRAIN_TIMEOUT_S:g} s before {sorted(flowing - self._caught_up)} caught up "
                    f"with the stop request (a host too slow to drain its queue, or stamps not on the wall clock)")
                break
            executor.spin_once(timeout_sec=0.05)
            if time.time_ns() - max(self._last_receive_ns.values()) > DRAIN_IDLE_S * 1e9:
                break   # nothing more came: the queue is empty

    def destroy_node(self) -> None:
        self._queue.put(None)   # after everything taken so far
        self._thread.join()
        try:
            self.bag.close()
        except Exception as error:  # noqa: BLE001 - as a failed write
            self.failure = self.failure or f"closing {self.bag.path} failed: {type(error).__name__}: {error}"
        parts = f" in {self.bag.parts} parts" if isinstance(self.bag, SplitBagWriter) else ""
        self.get_logger().info(f"bag {self.bag.path} closed: {self.bag.count} messages{parts}, "
                               f"at most {self.max_backlog} waited for the disk")
        super().destroy_node()


def message_stamp_ns(raw: bytes) -> int:
    """The stamp [ns] every recorded type starts with (``std_msgs/Header`` of JointState and
    DiagnosticArray, ``builtin_interfaces/Time`` of Clock), read from the CDR bytes: a
    4-byte encapsulation header (its second byte 1: little endian), int32 sec, uint32 nanosec."""
    sec, nanosec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return sec * 1_000_000_000 + nanosec


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
