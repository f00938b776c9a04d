"""``./hil bench can``: the bridge node under load on the host transport (python-can
``udp_multicast`` inside the private network namespace).

A rig stand-in process sends complete sensor cycles (the three RIG_SENSORS frames,
RIG_STATUS every 10th cycle) at a given cycle rate; the pump pressure of cycle k
carries k (1 kPa resolution), so that a monitor node on /hydraulics/sensors
counts lost cycles and measures CAN-to-topic latency (frame sent -> sensor message
received, same clock). Reports frames/s offered, cycles lost, latency median/p99
and the bridge's CPU. Not measured here: topic-to-CAN latency.

    ./hil bench can [--seconds 10] [--rates 1000,2667]
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import subprocess
import sys
import time

import numpy as np

from hydraulics_ctrl.benchmark import cpu_seconds

GROUP = "239.74.163.77"


def _rig(rate: float, seconds: float, start_at: float, out) -> None:
    import can

    from hydraulics_can.protocol import RIG_STATUS, RigProtocol
    protocol = RigProtocol()
    table = protocol.table
    values = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
    status = protocol.db.get_message_by_name(RIG_STATUS)
    sent = []
    with can.Bus(interface="udp_multicast", channel=GROUP) as bus:
        while time.time() < start_at:
            time.sleep(0.001)
        n = int(rate * seconds)
        t0 = time.monotonic()
        for k in range(n):
            if k % 10 == 0:
                bus.send(can.Message(arbitration_id=status.frame_id, is_extended_id=False,
                                     data=status.encode({"rig_counter": (k // 10) % 16, "rig_state": 2, "estop": 0,
                                                         "fault_bits": 0, "commands_rejected": 0})))
            values["pump_pressure"] = 1000.0 * (k + 1)
            frames = protocol.encode_sensors(values)
            sent.append(time.time())
            for frame in frames:
                bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
            delay = t0 + (k + 1) / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        achieved = n / (time.monotonic() - t0)
    out.put((sent, achieved))


def measure(rate: float, seconds: float) -> dict:
    import rclpy
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import SIGNAL_QOS
    bridge = subprocess.Popen([sys.executable, "-m", "hydraulics_hil.run", "can_bridge", "--ros-args", "-p",
                               "interface:=udp_multicast", "-p", f"channel:={GROUP}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    rclpy.init()
    node = rclpy.create_node("can_benchmark_monitor")
    received: dict[int, float] = {}

    def on_sensors(msg: JointState) -> None:
        k = round(msg.position[list(msg.name).index("pump_pressure")] / 1000.0) - 1
        received.setdefault(k, time.time())

    node.create_subscription(JointState, "/hydraulics/sensors", on_sensors, SIGNAL_QOS)
    from diagnostic_msgs.msg import DiagnosticArray

    from hydraulics_hil.ros import DIAGNOSTIC_QOS
    bridge_counts: dict[str, int] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == "hydraulics_can: bridge":
                values = {kv.key: kv.value for kv in status.values}
                bridge_counts["samples"] = int(values.get("samples", 0))
                bridge_counts["rejected"] = sum(int(v) for k, v in values.items() if k.startswith("rejected_")
                                                and not k.startswith("rejected_command_"))

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, DIAGNOSTIC_QOS)
    time.sleep(3.0)   # bridge and discovery up
    spawn = mp.get_context("spawn")   # a fresh interpreter: no rclpy state in the rig stand-in
    queue = spawn.Queue()
    start_at = time.time() + 1.0
    rig = spawn.Process(target=_rig, args=(rate, seconds, start_at, queue))
    rig.start()
    cpu0, wall0 = cpu_seconds(bridge.pid), time.monotonic()
    end = time.monotonic() + seconds + 3.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    cpu = (cpu_seconds(bridge.pid) - cpu0) / (time.monotonic() - wall0)
    sent, achieved = queue.get(timeout=30)
    rig.join(timeout=10)
    bridge.send_signal(2)
    bridge.wait(timeout=15)
    node.destroy_node()
    rclpy.shutdown()
    latency = np.array([received[k] - sent[k] for k in received if 0 <= k < len(sent)]) * 1e3
    return {"cycle_rate_hz": rate, "frames_per_s": achieved * 3.1, "cycles_sent": len(sent),
            "cycles_lost": len(sent) - len([k for k in received if 0 <= k < len(sent)]),
            "latency_median_ms": float(np.median(latency)) if latency.size else float("nan"),
            "latency_p99_ms": float(np.percentile(latency, 99)) if latency.size else float("nan"),
            "bridge_cpu_pct": 100 * cpu,
            # cycles the bridge decoded (its /diagnostics, once a second): loss before or after it
            "bridge_samples": bridge_counts.get("samples", -1), "bridge_rejected": bridge_counts.get("rejected", -1)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench can", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rates", default="1000,2667", help="sensor cycles per second (3.1 frames each)")
    args = parser.parse_args(argv)
    rows = [measure(float(r), args.seconds) for r in args.rates.split(",")]
    print(f"CAN bridge benchmark, udp_multicast in the private netns, {args.seconds:g} s per rate\n")
    print(f"{'cycles/s':>9} {'frames/s':>9} {'sent':>7} {'at bridge':>10} {'rejected':>9} {'lost':>6} "
          f"{'CAN->topic median ms':>21} {'p99 ms':>8} {'bridge CPU %':>13}")
    for r in rows:
        print(f"{r['cycle_rate_hz']:>9.0f} {r['frames_per_s']:>9.0f} {r['cycles_sent']:>7} {r['bridge_samples']:>10} "
              f"{r['bridge_rejected']:>9} {r['cycles_lost']:>6} "
              f"{r['latency_median_ms']:>21.3f} {r['latency_p99_ms']:>8.3f} {r['bridge_cpu_pct']:>13.1f}")
    print("'at bridge': complete cycles the bridge decoded (its /diagnostics, counted since it started); "
          "'lost': cycles that never reached the monitor")
    print("targets: >= 8,000 frames/s with zero loss, p99 CAN-to-topic <= 0.5 ms; topic-to-CAN not measured")
    figures = {}
    for r in rows:
        tag = f"{r['cycle_rate_hz']:.0f}hz"
        figures.update({f"frames_per_s_{tag}": round(r["frames_per_s"]), f"cycles_lost_{tag}": r["cycles_lost"],
                        f"latency_median_ms_{tag}": round(r["latency_median_ms"], 3),
                        f"latency_p99_ms_{tag}": round(r["latency_p99_ms"], 3),
                        f"bridge_cpu_pct_{tag}": round(r["bridge_cpu_pct"], 1),
                        f"cycles_decoded_at_bridge_{tag}": r["bridge_samples"]})
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
