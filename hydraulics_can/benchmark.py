"""``./hil bench can``: the bridge node under load on the host transport (python-can
``udp_multicast`` inside the private network namespace).

A rig stand-in process sends complete sensor cycles (the three RIG_SENSORS frames,
RIG_STATUS every 10th cycle) at a given cycle rate; the pump pressure of cycle k
carries k (1 kPa resolution), so that a monitor node on /hydraulics/sensors
counts lost cycles and measures CAN-to-topic latency (frame sent -> sensor message
received, same clock). At the 1 kHz operating point the monitor also publishes
1 kHz commands (index in the valve voltage) and the rig stand-in times their
frames: topic-to-CAN latency and lost commands. Reports frames/s offered,
cycles lost, latencies median/p99 and the bridge's CPU.

    ./hil bench can [--seconds 10] [--rates 1000,2667]
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import subprocess
import sys
import threading
import time

import numpy as np

from hydraulics_ctrl.benchmark import cpu_seconds

GROUP = "239.74.163.77"
BUS = {"interface": "udp_multicast", "channel": GROUP}  # --interface/--channel change it (vcan0 in the VM)


def _rig(rate: float, seconds: float, start_at: float, out, bus_config: dict) -> None:
    import can

    from hydraulics_can.protocol import COMMAND_MESSAGE, RIG_STATUS, RigProtocol
    protocol = RigProtocol()
    table = protocol.table
    values = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
    status = protocol.db.get_message_by_name(RIG_STATUS)
    sent = []
    commands: dict[int, float] = {}   # command index -> when its frame arrived here [s, wall clock]
    command_id = protocol.db.get_message_by_name(COMMAND_MESSAGE).frame_id
    stop = threading.Event()

    def listen() -> None:   # the rig's receive side: the bridge's command frames
        with can.Bus(**bus_config) as rx:
            while not stop.is_set():
                message = rx.recv(0.05)
                if message is not None and message.arbitration_id == command_id:
                    arrived = time.time()
                    values, _counter = protocol.decode_command(command_id, bytes(message.data), None)
                    if values["enable"] == 1.0:   # (the safe state carries no index)
                        commands.setdefault(command_index(values["valve_voltage"]), arrived)

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    with can.Bus(**bus_config) as bus:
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
    time.sleep(1.0)
    stop.set()
    listener.join(timeout=2.0)
    out.put((sent, achieved, commands))


def command_voltage(index: int) -> float:
    """The index of a benchmark command, carried in its valve voltage (1 mV steps)."""
    return -20.0 + 0.001 * (index % 40000)


def command_index(voltage: float) -> int:
    return round((voltage + 20.0) / 0.001)


def measure(rate: float, seconds: float, realtime: int = 0, startup_s: float = 3.0) -> dict:
    import rclpy
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import SIGNAL_QOS
    bridge = subprocess.Popen([sys.executable, "-m", "hydraulics_hil.run", "can_bridge", "--ros-args", "-p",
                               f"interface:={BUS['interface']}", "-p", f"channel:={BUS['channel']}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                              env=dict(os.environ, HIL_RT_PRIORITY=str(realtime)))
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
    # topic -> CAN: a 1 kHz command stream, its index in the valve voltage
    from hydraulics_hil.ros import signal_message
    from hydraulics_hil.signals import load_signal_table
    table = load_signal_table()
    command_pub = node.create_publisher(JointState, table.topics["command"], SIGNAL_QOS)
    command = dict(table.safe_command(), enable=1.0, drive_speed_setpoint=157.0)
    published: dict[int, float] = {}
    time.sleep(startup_s)   # bridge and discovery up
    spawn = mp.get_context("spawn")   # a fresh interpreter: no rclpy state in the rig stand-in
    queue = spawn.Queue()
    start_at = time.time() + max(1.0, startup_s / 2)   # the rig stand-in's interpreter starts first (VM: ~20 s)
    rig = spawn.Process(target=_rig, args=(rate, seconds, start_at, queue, dict(BUS)))
    rig.start()
    cpu0, wall0 = cpu_seconds(bridge.pid), time.monotonic()
    end = time.monotonic() + (start_at - time.time()) + seconds + 3.0
    # while the rig runs; only at the 1 kHz operating point: above it the monitor and the rig
    # stand-in (which also hears its own sensor frames) fall behind an extra stream on 2 cores
    commands_from, commands_until = (start_at + 0.5, start_at + seconds) if rate <= 1000.0 else (0.0, 0.0)
    next_command = 0.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.0005)
        now = time.time()
        if commands_from <= now < commands_until and time.monotonic() >= next_command:
            next_command = time.monotonic() + 0.001
            k = len(published)
            command["valve_voltage"] = command_voltage(k)
            published[k] = time.time()
            command_pub.publish(signal_message(command.keys(), command.values(), node.get_clock().now().to_msg()))
    cpu = (cpu_seconds(bridge.pid) - cpu0) / (time.monotonic() - wall0)
    sent, achieved, arrived = queue.get(timeout=30 + startup_s)
    rig.join(timeout=10)
    bridge.send_signal(2)
    bridge.wait(timeout=15)
    node.destroy_node()
    rclpy.shutdown()
    latency = np.array([received[k] - sent[k] for k in received if 0 <= k < len(sent)]) * 1e3
    down = np.array([arrived[k] - published[k] for k in arrived if k in published]) * 1e3
    return {"cycle_rate_hz": rate, "frames_per_s": achieved * 3.1, "cycles_sent": len(sent),
            "cycles_lost": len(sent) - len([k for k in received if 0 <= k < len(sent)]),
            "latency_median_ms": float(np.median(latency)) if latency.size else float("nan"),
            "latency_p99_ms": float(np.percentile(latency, 99)) if latency.size else float("nan"),
            "bridge_cpu_pct": 100 * cpu,
            "commands_published": len(published), "commands_arrived": len([k for k in arrived if k in published]),
            "command_latency_median_ms": float(np.median(down)) if down.size else float("nan"),
            "command_latency_p99_ms": float(np.percentile(down, 99)) if down.size else float("nan"),
            # cycles the bridge decoded (its /diagnostics, once a second): loss before or after it
            "bridge_samples": bridge_counts.get("samples", -1), "bridge_rejected": bridge_counts.get("rejected", -1)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench can", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rates", default="1000,2667", help="sensor cycles per second (3.1 frames each)")
    parser.add_argument("--realtime", type=int, default=0, metavar="PRIORITY",
                        help="run the bridge SCHED_FIFO at this priority (HIL_RT_PRIORITY)")
    parser.add_argument("--startup", type=float, default=3.0, help="wait for the bridge to come up [s] (VM: ~40)")
    parser.add_argument("--interface", default="udp_multicast", help="python-can interface (socketcan in the VM)")
    parser.add_argument("--channel", default=GROUP, help="channel (vcan0 in the VM)")
    args = parser.parse_args(argv)
    BUS.update(interface=args.interface, channel=args.channel)
    rows = [measure(float(r), args.seconds, args.realtime, args.startup) for r in args.rates.split(",")]
    print(f"CAN bridge benchmark, {args.interface} {args.channel}, {args.seconds:g} s per rate"
          + (f", bridge SCHED_FIFO {args.realtime}" if args.realtime else "") + "\n")
    print(f"{'cycles/s':>9} {'frames/s':>9} {'sent':>7} {'at bridge':>10} {'rejected':>9} {'lost':>6} "
          f"{'CAN->topic median ms':>21} {'p99 ms':>8} {'bridge CPU %':>13} {'commands':>9} {'arrived':>8} "
          f"{'topic->CAN median ms':>21} {'p99 ms':>8}")
    for r in rows:
        print(f"{r['cycle_rate_hz']:>9.0f} {r['frames_per_s']:>9.0f} {r['cycles_sent']:>7} {r['bridge_samples']:>10} "
              f"{r['bridge_rejected']:>9} {r['cycles_lost']:>6} "
              f"{r['latency_median_ms']:>21.3f} {r['latency_p99_ms']:>8.3f} {r['bridge_cpu_pct']:>13.1f} "
              f"{r['commands_published']:>9} {r['commands_arrived']:>8} {r['command_latency_median_ms']:>21.3f} "
              f"{r['command_latency_p99_ms']:>8.3f}")
    print("'at bridge': complete cycles the bridge decoded (its /diagnostics, counted since it started); "
          "'lost': cycles that never reached the monitor")
    print("topic->CAN: 1 kHz commands published here (index in the valve voltage) to their frame at the rig stand-in,"
          " at the 1 kHz operating point only; the bridge reads the newest command (depth 1), so a command that a"
          " newer one replaced before the bridge's executor got to it is not sent ('commands - arrived')")
    print("targets: >= 8,000 frames/s with zero loss, p99 CAN-to-topic <= 0.5 ms")
    figures = {"bridge_rt_priority": args.realtime}
    for r in rows:
        tag = f"{r['cycle_rate_hz']:.0f}hz"
        figures.update({f"frames_per_s_{tag}": round(r["frames_per_s"]), f"cycles_lost_{tag}": r["cycles_lost"],
                        f"latency_median_ms_{tag}": round(r["latency_median_ms"], 3),
                        f"latency_p99_ms_{tag}": round(r["latency_p99_ms"], 3),
                        f"bridge_cpu_pct_{tag}": round(r["bridge_cpu_pct"], 1),
                        f"cycles_decoded_at_bridge_{tag}": r["bridge_samples"],
                        f"commands_superseded_{tag}": r["commands_published"] - r["commands_arrived"],
                        f"command_latency_median_ms_{tag}": round(r["command_latency_median_ms"], 3),
                        f"command_latency_p99_ms_{tag}": round(r["command_latency_p99_ms"], 3)})
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
