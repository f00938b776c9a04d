"""Player node: publishes a rosbag2 bag's messages with their recorded timing.

Options: a rate factor, a start offset, looping, topic remapping
(``remap: ["/a:=/b"]``), and an as-fast-as-possible mode that publishes
``/clock`` from the bag's time for sim-time consumers. Bags from the recorder
and from ``ros2 bag record`` (MCAP or sqlite3) play the same way. A bag that
cannot be read stops the node with an error naming the file.
"""
from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from hydraulics_hil.bag import BagError, read_raw
from hydraulics_hil.ros import DIAGNOSTIC_QOS, PUBLISH_QOS, declare_parameters, run_node

PARAMETERS = {
    "bag": ("", "bag directory to play"),
    "rate": (1.0, "playback speed factor (2.0 = twice as fast)"),
    "start_offset_s": (0.0, "skip this much of the bag's beginning [s]"),
    "loop": (False, "start again at the end"),
    "remap": ([""], "topic remappings FROM:=TO"),
    "fast": (False, "as fast as possible, publishing /clock from the bag's time"),
    "partial": (False, "play what is readable of a damaged bag or split recording (skipped parts are logged)"),
    "wait_for_subscriber_s": (0.0, "wait up to this long for a subscriber on any played topic before playing [s]"),
    "exit_at_end": (True, "exit after the last message (no loop) and linger_s; false: stay until stopped"),
    "linger_s": (1.0, "after the last message, stay this long before the exit [s] (readers take what is in "
                      "flight; fast mode repeats the last /clock meanwhile)"),
}


ACK_TIMEOUT_S = 5.0   # at the exit, the longest wait for the readers' acknowledgements
FAST_BURST = 4  # messages per tick in fast mode (~8,000 messages/s at most: a Python subscriber keeps up)


class PlayerNode(Node):
    def __init__(self) -> None:
        super().__init__("hydraulics_player")
        cfg = declare_parameters(self, PARAMETERS)
        if not cfg["bag"]:
            raise BagError("no bag given: -p bag:=PATH")
        self.bag = str(cfg["bag"])
        self.rate = float(cfg["rate"])
        if not self.rate > 0:
            raise BagError(f"rate must be positive, not {self.rate}")
        remap = dict(item.split(":=", 1) for item in cfg["remap"] if item)
        self.messages = []
        types = {}
        skipped: list = []
        for topic, msgtype, t_ns, raw in read_raw(self.bag, partial=bool(cfg["partial"]), skipped=skipped):
            self.messages.append((remap.get(topic, topic), t_ns, raw))   # raises BagError naming the bag
            types[remap.get(topic, topic)] = msgtype
        if bool(cfg["fast"]) and any(m[0] == "/clock" for m in self.messages):
            # the player's own /clock (the bag's time) replaces the recorded one: two clocks would fight
            self.messages = [m for m in self.messages if m[0] != "/clock"]
            types.pop("/clock", None)
            self.get_logger().info("fast mode: the recorded /clock is not replayed; the player publishes its own")
        for file, position, reason in skipped:
            self.get_logger().warning(f"{file}: {reason}" if position is None else
                                      f"skipped the unreadable rest of {file} after message {position}: {reason}")
        if not self.messages:
            raise BagError(f"{self.bag}: no messages")
        self.messages.sort(key=lambda m: m[1])
        start = self.messages[0][1] + int(float(cfg["start_offset_s"]) * 1e9)
        self.messages = [m for m in self.messages if m[1] >= start]
        self.t0_bag = start
        self.loop = bool(cfg["loop"])
        self.linger_s = float(cfg["linger_s"])
        self.exit_at_end = bool(cfg["exit_at_end"])
        self.ended_at = 0.0
        self.fast = bool(cfg["fast"])
        self.publishers_ = {}
        for topic, msgtype in types.items():
            qos = DIAGNOSTIC_QOS if msgtype.startswith("diagnostic_msgs") else PUBLISH_QOS
            self.publishers_[topic] = self.create_publisher(get_message(msgtype), topic, qos)
        self.clock = self.create_publisher(Clock, "/clock", PUBLISH_QOS) if self.fast else None
        self.index = 0
        self.published = 0
        self.wait_until = time.monotonic() + float(cfg["wait_for_subscriber_s"])
        self.t0_wall: float | None = None
        self._clock_held = 0.0
        self.create_timer(0.0005, self.on_tick)
        self.get_logger().info(f"playing {self.bag}: {len(self.messages)} messages on {sorted(types)}, "
                               f"rate {self.rate}" + (", as fast as possible" if self.fast else ""))

    def on_tick(self) -> None:
        if self.t0_wall is None:
            if (not any(p.get_subscription_count() for p in self.publishers_.values())
                    and time.monotonic() < self.wait_until):
                return
            self.t0_wall = time.monotonic()
        if self.index >= len(self.messages):
            if not self.loop:
                self._hold_clock()
                if self.exit_at_end and time.monotonic() >= self.ended_at + self.linger_s:
                    unacked = self._wait_for_readers(ACK_TIMEOUT_S)
                    self.get_logger().info(f"done: exiting {self.linger_s:g} s after the end of {self.bag}"
                                           + (f" ({', '.join(unacked)}: not every message acknowledged by its "
                                              f"readers in {ACK_TIMEOUT_S:g} s)" if unacked else ""))
                    self.context.try_shutdown()   # ends run_node's spin loop: exit 0
                return
            self.index = 0
            self.t0_wall = time.monotonic()
        elapsed_bag_ns = (time.monotonic() - self.t0_wall) * self.rate * 1e9
        # fast: a bounded burst per 0.5 ms tick, so that (Python) subscribers with a
        # keep-last 500 history keep up instead of losing what overflows
        budget = FAST_BURST if self.fast else len(self.messages)
        while self.index < len(self.messages) and budget > 0:
            topic, t_ns, raw = self.messages[self.index]
            if not self.fast and t_ns - self.t0_bag > elapsed_bag_ns:
                break
            if self.clock is not None:
                self.clock.publish(Clock(clock=Time(nanoseconds=t_ns).to_msg()))
            self.publishers_[topic].publish(raw)
            self.index += 1
            self.published += 1
            budget -= 1
        if self.index >= len(self.messages) and not self.loop:
            self.ended_at = time.monotonic()
            self.get_logger().info(f"end of {self.bag}: {self.published} messages published")

    def _wait_for_readers(self, timeout_s: float) -> list[str]:
        """Before the exit: wait (up to ``timeout_s`` in all) until the reliable readers have
        acknowledged every message; what a process takes with it when it exits is lost, and a
        reader that fell behind (a loaded host) lost the end of the bag that way. Returns the
        topics still not acknowledged."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout_s
        unacked = []
        for topic, publisher in sorted(self.publishers_.items()) + ([("/clock", self.clock)] if self.clock else []):
            left = max(0.0, deadline - time.monotonic())
            if not publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                unacked.append(topic)
        return unacked

    def _hold_clock(self) -> None:
        """Fast mode, after the end: repeat the bag's last time at 10 Hz, so that a sim-time
        consumer whose keep-last history overflowed (it lost the last /clock) still sees the end."""
        now = time.monotonic()
        if self.clock is None or now < self._clock_held:
            return
        self._clock_held = now + 0.1
        self.clock.publish(Clock(clock=Time(nanoseconds=self.messages[-1][1]).to_msg()))


def get_message(msgtype: str):
    """The message class of ``pkg/msg/Name``."""
    import importlib
    package, _msg, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def main(args: list[str] | None = None) -> int:
    return run_node(PlayerNode, __doc__.strip().splitlines()[0], PARAMETERS, args)


if __name__ == "__main__":
    raise SystemExit(main())
