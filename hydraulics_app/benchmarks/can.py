"""``./hil bench can``: the bridge node under load on the host transport (python-can
``udp_multicast`` inside the private network namespace).

A rig stand-in process sends complete sensor cycles (the five RIG_SENSORS frames,
RIG_STATUS every 10th cycle) at a given cycle rate; the pump pressure of cycle k
carries k (1 kPa resolution), so that a monitor node on /hydraulics/sensors
counts lost cycles and measures CAN-to-topic latency (frame sent -> sensor message
received, same clock). At the 1 kHz operating point the monitor also publishes
1 kHz commands (index in the valve voltage) as the bridge's authorised controller,
arms it, and the rig stand-in times their
frames: topic-to-CAN latency and lost commands. Reports frames/s offered,
cycles lost, latencies median/p99 and the bridge's CPU.

    ./hil bench can [--seconds 10] [--rates 1000,1621]

The second rate offers the ~8,270 frames/s of the target (it was 2,667 cycles/s while a
cycle had four sensor frames: 4.1 frames per cycle with the status, now 5.1).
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

from hydraulics_app.benchmarks.loop import cpu_seconds

GROUP = "239.74.163.77"
BUS = {"interface": "udp_multicast", "channel": GROUP}  # --interface/--channel change it (vcan0 in the VM)


def _rig(rate: float, seconds: float, go, out, bus_config: dict) -> None:
    """The rig stand-in: builds its frames, says so on ``out``, takes the start time [s,
    wall clock] from ``go``, sends, and puts (send times, cycles/s achieved, command
    arrivals) on ``out``."""
    import can

    from hydraulics_can.protocol import COMMAND_MESSAGE, STATE_RUNNING, RigProtocol
    protocol = RigProtocol()
    table = protocol.table
    values = {n: 0.5 * (table.by_name(n).minimum + table.by_name(n).maximum) for n in protocol.sensor_signal_names}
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

    # every frame built before the clock starts (cantools' encoding costs about what the
    # send does): the stand-in then only sends, so that it measures the bridge and does not
    # starve first (before: 4,903 frames/s offered of 8,267 at 2,667 cycles/s)
    n = int(rate * seconds)
    cycles = []
    for k in range(n):
        frames = []
        if k % 10 == 0:
            status = protocol.encode_status(k // 10, STATE_RUNNING)
            frames.append(can.Message(arbitration_id=status.arbitration_id, is_extended_id=False, data=status.data))
        values["pump_pressure"] = 1000.0 * (k + 1)
        frames += [can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)
                   for f in protocol.encode_sensors(values, k)]
        cycles.append(frames)
    # the command stream runs at the 1 kHz point only (see measure()); above it a listener
    # would only take every sensor frame of this process off the group, competing with the sends
    listener = threading.Thread(target=listen, daemon=True)
    if rate <= 1000.0:
        listener.start()
    with can.Bus(**bus_config) as bus:
        out.put("ready")
        start_at = go.get()
        while time.time() < start_at:
            time.sleep(0.001)
        t0 = time.monotonic()
        for k, frames in enumerate(cycles):
            sent.append(time.time())
            for message in frames:
                bus.send(message)
            delay = t0 + (k + 1) / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        achieved = n / (time.monotonic() - t0)
    time.sleep(1.0)
    stop.set()
    if listener.is_alive():
        listener.join(timeout=2.0)
    out.put((sent, achieved, commands))


def command_voltage(index: int) -> float:
    """The index of a benchmark command, carried in its valve voltage (1 mV steps)."""
    return -20.0 + 0.001 * (index % 40000)


def command_index(voltage: float) -> int:
    return round((voltage + 20.0) / 0.001)


def _percentiles(values_ms) -> tuple[float, float]:
    """(median, p99) [ms] of a sequence or array; NaN when empty."""
    if len(values_ms) == 0:
        return float("nan"), float("nan")
    return float(np.median(values_ms)), float(np.percentile(values_ms, 99))


def frames_per_cycle() -> float:
    """The frames of one sensor cycle on the bus, the rig's status (every 10th cycle) included."""
    from hydraulics_can.protocol import RigProtocol
    return len(RigProtocol().sensor_messages) + 0.1


def measure(rate: float, seconds: float, realtime: int = 0, startup_s: float = 3.0,
            cycle_window_s: float = 0.02) -> dict:
    """One operating point. The monitor spins an executor of its own (a 1 kHz timer publishes
    the commands), so that it does not busy-wait for a core that the bridge needs; a sensor
    message's way is timed in stages, all on the host's wall clock:

    - rig stand-in ``send`` -> kernel receive of the cycle's last frame at the bridge (the
      message's stamp): the rig stand-in's python-can send path and the transport;
    - kernel receive -> the bridge's ``publish`` (DDS source timestamp): **CAN to topic**;
    - kernel receive -> the monitor's DDS reader has it (DDS reception timestamp);
    - rig stand-in ``send`` -> the monitor's callback runs (end to end).
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import DIAGNOSTIC_QOS, SIGNAL_QOS, signal_message
    from hydraulics_hil.signals import load_signal_table
    bridge = subprocess.Popen([sys.executable, "-m", "hydraulics_app.run", "can_bridge", "--ros-args", "-p",
                               f"interface:={BUS['interface']}", "-p", f"channel:={BUS['channel']}",
                               "-p", f"cycle_window_s:={cycle_window_s}",
                               "-p", "authorised_controller:=/can_benchmark_monitor"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                              env=dict(os.environ, HIL_RT_PRIORITY=str(realtime)))
    rclpy.init()
    node = rclpy.create_node("can_benchmark_monitor")
    received: dict[int, tuple[float, float, float, float]] = {}   # k -> (stamp, published, delivered, callback)

    def on_sensors(msg: JointState, info: dict) -> None:
        k = round(msg.position[list(msg.name).index("pump_pressure")] / 1000.0) - 1
        if k not in received:
            received[k] = (msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
                           1e-9 * info["source_timestamp"], 1e-9 * info["received_timestamp"], time.time())

    node.create_subscription(JointState, "/hydraulics/sensors", on_sensors, SIGNAL_QOS)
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
    table = load_signal_table()
    command_pub = node.create_publisher(JointState, table.topics["command"], SIGNAL_QOS)
    command = dict(table.safe_command(), enable=1.0, drive_speed_setpoint=157.0)
    published: dict[int, float] = {}
    window = [0.0, 0.0]   # wall-clock window of the command stream

    sequence = [0]

    def on_command_timer() -> None:
        # from 0.5 s before the window on (the bridge arms meanwhile); counted inside it
        if window[0] - 0.5 <= time.time() < window[1]:
            k = sequence[0]
            sequence[0] += 1
            command["valve_voltage"] = command_voltage(k)
            if time.time() >= window[0]:
                published[k] = time.time()
            command_pub.publish(signal_message(command.keys(), command.values(), node.get_clock().now().to_msg()))

    node.create_timer(0.001, on_command_timer)
    from std_msgs.msg import String

    from hydraulics_hil.ros import REQUEST_QOS
    arm = node.create_publisher(String, table.topics["arm"], REQUEST_QOS)
    node.create_timer(0.1, lambda: arm.publish(String(data="arm")))   # the bridge sends live commands once armed
    executor = SingleThreadedExecutor()   # (EventsExecutor gives no message info: SystemError)
    executor.add_node(node)
    time.sleep(startup_s)   # bridge and discovery up
    spawn = mp.get_context("spawn")   # a fresh interpreter: no rclpy state in the rig stand-in
    queue, go = spawn.Queue(), spawn.Queue()
    rig = spawn.Process(target=_rig, args=(rate, seconds, go, queue, dict(BUS)))
    rig.start()
    ready_by = time.monotonic() + 60.0 + 10 * startup_s   # its interpreter and frames (VM: ~20 s and more)
    while queue.empty():
        if time.monotonic() > ready_by or not rig.is_alive():
            rig.kill()
            bridge.kill()
            raise RuntimeError(f"the rig stand-in did not come up (exit code {rig.exitcode})")
        executor.spin_once(timeout_sec=0.05)
    assert queue.get() == "ready"
    start_at = time.time() + 0.2
    go.put(start_at)
    cpu0, wall0 = cpu_seconds(bridge.pid), time.monotonic()
    end = time.monotonic() + (start_at - time.time()) + seconds + 3.0
    # while the rig runs; only at the 1 kHz operating point: above it the monitor and the rig
    # stand-in (which also hears its own sensor frames) fall behind an extra stream on 2 cores
    if rate <= 1000.0:
        window[:] = [start_at + 1.0, start_at + seconds]
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    cpu = (cpu_seconds(bridge.pid) - cpu0) / (time.monotonic() - wall0)
    sent, achieved, arrived = queue.get(timeout=30 + startup_s)
    rig.join(timeout=10)
    bridge.send_signal(2)
    bridge.wait(timeout=15)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    ks = [k for k in received if 0 <= k < len(sent)]
    stages = np.array([(sent[k], *received[k]) for k in ks]).reshape(-1, 5) * 1e3   # [ms]
    down = [1e3 * (arrived[k] - published[k]) for k in arrived if k in published]
    figures = {"cycle_rate_hz": rate, "frames_per_s": achieved * frames_per_cycle(), "cycles_sent": len(sent),
               "cycles_lost": len(sent) - len(ks), "bridge_cpu_pct": 100 * cpu,
               "commands_published": len(published), "commands_arrived": len([k for k in arrived if k in published]),
               # cycles the bridge decoded (its /diagnostics, once a second): loss before or after it
               "bridge_samples": bridge_counts.get("samples", -1), "bridge_rejected": bridge_counts.get("rejected", -1)}
    for name, (a, b) in STAGES.items():
        figures[f"{name}_median_ms"], figures[f"{name}_p99_ms"] = _percentiles(stages[:, b] - stages[:, a])
    figures["command_latency_median_ms"], figures["command_latency_p99_ms"] = _percentiles(down)
    return figures


# stage name -> (from, to) columns of (rig send, kernel receive at the bridge, publish, DDS delivery, callback)
STAGES = {"rig_to_kernel": (0, 1), "latency": (1, 2), "delivery": (1, 3), "end_to_end": (0, 4)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench can", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rates", default="1000,1621",
                        help=f"sensor cycles per second ({frames_per_cycle():g} frames each)")
    parser.add_argument("--realtime", type=int, default=0, metavar="PRIORITY",
                        help="run the bridge SCHED_FIFO at this priority (HIL_RT_PRIORITY)")
    parser.add_argument("--startup", type=float, default=3.0, help="wait for the bridge to come up [s] (VM: ~40)")
    parser.add_argument("--cycle-window", type=float, default=0.02, metavar="S",
                        help="the bridge's cycle_window_s: the rig stand-in is a Python process whose four sends "
                             "of a cycle are at times preempted for ms (1 ms, the bridge's default, rejects those "
                             "cycles as incomplete: ~0.3 %% at 1 kHz here)")
    parser.add_argument("--interface", default="udp_multicast", help="python-can interface (socketcan in the VM)")
    parser.add_argument("--channel", default=GROUP, help="channel (vcan0 in the VM)")
    args = parser.parse_args(argv)
    BUS.update(interface=args.interface, channel=args.channel)
    rows = [measure(float(r), args.seconds, args.realtime, args.startup, args.cycle_window)
            for r in args.rates.split(",")]
    print(f"CAN bridge benchmark, {args.interface} {args.channel}, {args.seconds:g} s per rate, "
          f"bridge cycle window {1e3 * args.cycle_window:g} ms"
          + (f", bridge SCHED_FIFO {args.realtime}" if args.realtime else "") + "\n")
    columns = [("cycles/s", "cycle_rate_hz", 9, ".0f"), ("frames/s", "frames_per_s", 9, ".0f"),
               ("sent", "cycles_sent", 6, "d"), ("at bridge", "bridge_samples", 9, "d"),
               ("rejected", "bridge_rejected", 8, "d"), ("lost", "cycles_lost", 5, "d"),
               ("CAN->topic ms", "latency_median_ms", 13, ".3f"), ("p99", "latency_p99_ms", 7, ".3f"),
               ("delivered ms", "delivery_median_ms", 12, ".3f"), ("p99", "delivery_p99_ms", 7, ".3f"),
               ("end-to-end ms", "end_to_end_median_ms", 13, ".3f"), ("p99", "end_to_end_p99_ms", 7, ".3f"),
               ("bridge CPU %", "bridge_cpu_pct", 12, ".1f"), ("commands", "commands_published", 8, "d"),
               ("arrived", "commands_arrived", 7, "d"), ("topic->CAN ms", "command_latency_median_ms", 13, ".3f"),
               ("p99", "command_latency_p99_ms", 7, ".3f")]
    print(" ".join(f"{title:>{width}}" for title, _key, width, _fmt in columns))
    for r in rows:
        print(" ".join(f"{r[key]:>{width}{fmt}}" for _title, key, width, fmt in columns))
    print("latencies on the host's wall clock, median and p99 [ms]:\n"
          "  CAN->topic: kernel receive of a cycle's last frame at the bridge (the message's stamp) -> the bridge"
          " publishes it (DDS source timestamp)\n"
          "  delivered: the same kernel receive -> the monitor's DDS reader has the message (DDS reception"
          " timestamp)\n"
          "  end-to-end: the rig stand-in calls send -> the monitor's callback runs (adds python-can's send path"
          " and the monitor's executor)\n"
          "  topic->CAN: 1 kHz commands published by the monitor (index in the valve voltage) -> their frame at"
          " the rig stand-in, at the 1 kHz operating point only; the bridge reads the newest command (depth 1),"
          " so a command that a newer one replaced before the bridge got to it is not sent ('commands - arrived')")
    print("'at bridge': complete cycles the bridge decoded (its /diagnostics, counted since it started); "
          "'lost': cycles that never reached the monitor")
    print("targets: >= 8,000 frames/s with zero loss, p99 CAN-to-topic <= 0.5 ms")
    figures = {"bridge_rt_priority": args.realtime, "cycle_window_ms": 1e3 * args.cycle_window}
    for r in rows:
        tag = f"{r['cycle_rate_hz']:.0f}hz"
        figures.update({f"frames_per_s_{tag}": round(r["frames_per_s"]), f"cycles_lost_{tag}": r["cycles_lost"],
                        f"cycles_decoded_at_bridge_{tag}": r["bridge_samples"],
                        f"bridge_cpu_pct_{tag}": round(r["bridge_cpu_pct"], 1),
                        f"commands_superseded_{tag}": r["commands_published"] - r["commands_arrived"]})
        for key in ("latency", "delivery", "end_to_end", "rig_to_kernel", "command_latency"):
            for q in ("median", "p99"):
                figures[f"{key}_{q}_ms_{tag}"] = round(r[f"{key}_{q}_ms"], 3)
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
