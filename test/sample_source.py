"""A stand-in sensor source for the controller tests, in its own process: it publishes
/hydraulics/sensors at 1 kHz (on SCHED_FIFO when ``HIL_RT_PRIORITY`` is set) so that the
samples keep coming while the test process is busy recording. (Published from the test
process's own executor, a loaded CI run sent ~400 samples in 2 s, and the controller
rightly went safe for want of them.)

Good values until a line ``bad`` arrives on stdin; then NaN pump pressure for 0.5 s,
an out-of-range pump pressure (1e9 Pa) for 0.5 s, good values for 1 s, and exit, printing
the phases' start times (ROS time, ns) as one line of JSON. Also exits on stdin EOF.
A line ``age S`` stamps the samples from then on S seconds before their publication (as a
queue that delivers them late would; the environment's ``SAMPLE_AGE_S`` from the start)."""
from __future__ import annotations

import json
import math
import os
import sys
import threading
import time

GOOD = {"pump_pressure": 5.0e6, "swash_angle": 0.1, "drive_speed": 157.0, "load_flow": 3.0e-4,
        "control_pressure": 2.0e6}
PHASES = (("nan", 0.5, math.nan), ("out_of_range", 0.5, 1.0e9), ("good_again", 1.0, GOOD["pump_pressure"]))
PERIOD_S = 1e-3


def main() -> int:
    from hydraulics_hil.realtime import realtime_from_environment

    realtime_from_environment()
    import rclpy
    from rclpy.time import Time

    from hydraulics_hil.ros import SIGNAL_QOS, signal_message
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("sample_source")
    publisher = node.create_publisher(JointState, "/hydraulics/sensors", SIGNAL_QOS)
    started = threading.Event()
    closed = threading.Event()
    age_ns = [round(float(os.environ.get("SAMPLE_AGE_S", "0")) * 1e9)]

    def read_stdin() -> None:
        for line in sys.stdin:
            if line.strip() == "bad":
                started.set()
            elif line.startswith("age "):
                age_ns[0] = round(float(line.split()[1]) * 1e9)
        closed.set()

    threading.Thread(target=read_stdin, daemon=True).start()
    values = dict(GOOD)
    starts: dict[str, int] = {}
    phase, phase_end = -1, math.inf
    deadline = time.monotonic()
    while not closed.is_set():
        now = time.monotonic()
        if started.is_set() and phase < 0:
            phase, phase_end = 0, now + PHASES[0][1]
            starts[PHASES[0][0]] = node.get_clock().now().nanoseconds
        elif phase >= 0 and now >= phase_end:
            phase += 1
            if phase == len(PHASES):
                break
            phase_end = now + PHASES[phase][1]
            starts[PHASES[phase][0]] = node.get_clock().now().nanoseconds
        if phase >= 0:
            values["pump_pressure"] = PHASES[phase][2]
        stamp = Time(nanoseconds=node.get_clock().now().nanoseconds - age_ns[0]).to_msg()
        publisher.publish(signal_message(values.keys(), values.values(), stamp))
        deadline += PERIOD_S
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            deadline = time.monotonic()  # late (a stall): no burst of catch-up samples
    starts["end"] = node.get_clock().now().nanoseconds
    print(json.dumps(starts), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
