"""Helpers for tests that start nodes as separate processes and talk to them."""
from __future__ import annotations

import time
from collections.abc import Callable

from hydraulics_app.processes import ROOT, NodeProcess  # noqa: F401 - the tests' way to start a node


def spin_until(node, predicate: Callable[[], bool], timeout: float, events: bool = False) -> bool:
    """Spin ``node`` (single-threaded) until ``predicate()`` or ``timeout`` [s]. ``events``:
    on rclpy's EventsExecutor, which takes a 1 kHz stream at a fraction of the CPU (its
    callbacks get no message info)."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    executor = (EventsExecutor(context=node.context) if events
                else rclpy.executors.SingleThreadedExecutor(context=node.context))
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    next_check = 0.0
    try:
        while (now := time.monotonic()) < deadline:
            # the predicate every 10 ms, not after every message: one that scans what a
            # 1 kHz stream recorded, checked per message, made this process fall seconds behind
            if now >= next_check:
                if predicate():
                    return True
                next_check = now + 0.01
            executor.spin_once(timeout_sec=0.01)
        return predicate()
    finally:
        executor.remove_node(node)
        executor.shutdown()


class Commander:
    """The test process as the authorised controller of a sim node or bridge: whole
    commands (the signal table's safe command with the given values in place) stamped
    with the node's clock, and arm / disarm / reset requests. Start the commanded node
    with ``params=commander.params()``; ``signals``: the commanded rig's signal table."""

    def __init__(self, node, qos=None, signals: str = "ep_bench/signals.yaml") -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Empty, String

        from hydraulics_hil.ros import REQUEST_QOS, SIGNAL_QOS
        from hydraulics_hil.signals import load_signal_table

        self.node = node
        self.safe = load_signal_table(signals).safe_command()
        self.command = node.create_publisher(JointState, "/hydraulics/command", qos or SIGNAL_QOS)
        self.arm_publisher = node.create_publisher(String, "/hydraulics/arm", REQUEST_QOS)
        self.reset_publisher = node.create_publisher(Empty, "/hydraulics/reset", REQUEST_QOS)
        self._String, self._Empty = String, Empty

    def params(self, **more: object) -> dict[str, object]:
        return {"authorised_controller": self.node.get_fully_qualified_name(), **more}

    def message(self, values: dict[str, float], stamp=None):
        from hydraulics_hil.ros import signal_message

        command = {**self.safe, **values}
        return signal_message(command.keys(), command.values(), stamp or self.node.get_clock().now().to_msg())

    def send(self, values: dict[str, float], stamp=None) -> None:
        self.command.publish(self.message(values, stamp))

    def arm(self) -> None:
        self.arm_publisher.publish(self._String(data="arm"))

    def disarm(self) -> None:
        self.arm_publisher.publish(self._String(data="disarm"))

    def reset(self) -> None:
        self.reset_publisher.publish(self._Empty())

    def destroy(self) -> None:
        for publisher in (self.command, self.arm_publisher, self.reset_publisher):
            self.node.destroy_publisher(publisher)
