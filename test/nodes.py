"""Helpers for tests that start nodes as separate processes and talk to them."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


class NodeProcess:
    """A project executable started as its own process (``python -m hydraulics_hil.run``)."""

    def __init__(self, exe: str, *args: str, params: dict[str, object] | None = None,
                 params_file: str | None = None, env: dict[str, str] | None = None) -> None:
        ros_args: list[str] = []
        if params_file or params:
            ros_args.append("--ros-args")
        if params_file:
            ros_args += ["--params-file", params_file]
        for name, value in (params or {}).items():
            ros_args += ["-p", f"{name}:={value}"]
        self.command = [sys.executable, "-m", "hydraulics_hil.run", exe, *args, *ros_args]
        self.process = subprocess.Popen(self.command, cwd=ROOT, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, env={**os.environ, **(env or {})})
        self.lines: list[str] = []   # its output so far (a thread reads it as it comes)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def alive(self) -> bool:
        return self.process.poll() is None

    def wait_for(self, text: str, timeout: float = 120.0) -> None:
        """Until a line of the node's output contains ``text``: an observed event (a node's
        start-up takes seconds on a loaded host), not a fixed delay."""
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            assert self.alive(), f"{self.command} exited ({self.process.returncode}) before saying {text!r}:\n{self.output}"
            assert time.monotonic() < deadline, f"{self.command} did not say {text!r} in {timeout} s:\n{self.output}"
            time.sleep(0.02)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        if self.alive():
            self.process.send_signal(sig)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            self._reader.join(timeout=5.0)
            raise AssertionError(f"{self.command} did not stop within {timeout} s:\n{self.output}")
        self._reader.join(timeout=5.0)
        return self.process.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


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
    with ``params=commander.params()``."""

    def __init__(self, node, qos=None) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Empty, String

        from hydraulics_hil.ros import REQUEST_QOS, SIGNAL_QOS
        from hydraulics_hil.signals import load_signal_table

        self.node = node
        self.safe = load_signal_table().safe_command()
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
