"""``./hil run rig_reset``: clear a latched safety fault of the sim node or the CAN bridge
(and, through the bridge, the rig's): one ``std_msgs/Empty`` on the reset topic, sent
once a node that takes it has matched. The plant side is then disarmed; it runs again
when the authorised controller asks to arm (it does every 0.1 s while it controls)."""
from __future__ import annotations

import sys
import time


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="rig_reset", description=__doc__.splitlines()[0])
    parser.add_argument("--wait", type=float, default=5.0, help="how long to wait for a node that takes it [s]")
    args = parser.parse_args(argv)
    import rclpy
    from std_msgs.msg import Empty

    from hydraulics_hil.ros import REQUEST_QOS
    from hydraulics_hil.signals import load_signal_table

    topic = load_signal_table().topics["reset"]
    rclpy.init()
    node = rclpy.create_node("hydraulics_rig_reset")
    try:
        publisher = node.create_publisher(Empty, topic, REQUEST_QOS)
        deadline = time.monotonic() + args.wait
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                print(f"rig_reset: no node takes {topic} (is the sim node or the bridge running?)", file=sys.stderr)
                return 1
            time.sleep(0.05)
        publisher.publish(Empty())
        time.sleep(0.2)   # (reliable: delivered before the participant goes)
        print(f"reset sent on {topic} to {publisher.get_subscription_count()} node(s)")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
