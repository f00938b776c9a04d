"""Closed-loop timing benchmark (``./hil bench loop``): the sim node and the
controller node in real time at 1 kHz as separate processes.

Reports lost messages (sensor samples missing at the controller, counted from
the samples' stamps; sensor and command messages missing at a monitor in this
process, from rclpy's sequence numbers), period jitter |T - 1 ms| of both loops
(median, p99, max), sensor-to-command latency (sample time at the sim to the
command's publication, median and p99), compute time, and CPU per process.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from hydraulics_hil.loopstats import SequenceCounter
from hydraulics_hil.paths import config_file

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat", encoding="ascii") as handle:
        fields = handle.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime + stime


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./hil bench loop", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="measured duration [s]")
    parser.add_argument("--warmup", type=float, default=3.0, help="time before measuring [s]")
    parser.add_argument("--no-monitor", action="store_true",
                        help="do not subscribe to the 1 kHz topics here (on 2 cores the monitor competes "
                             "with the two nodes); losses then come from the controller's count only")
    parser.add_argument("--realtime", type=int, default=0, metavar="PRIORITY",
                        help="run both nodes SCHED_FIFO at this priority (1-99), the sim pinned to CPU 0 and "
                             "the controller to CPU 1 (HIL_RT_PRIORITY / HIL_CPUS, as on a bench PC)")
    args = parser.parse_args(argv)

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import DIAGNOSTIC_QOS, SIGNAL_QOS

    def environment(cpu: int) -> dict[str, str]:
        if not args.realtime:
            return dict(os.environ)
        return dict(os.environ, HIL_RT_PRIORITY=str(args.realtime), HIL_CPUS=str(cpu % (os.cpu_count() or 1)))

    procs = {
        "sim_node": subprocess.Popen([sys.executable, "-m", "hydraulics_app.run", "sim_node"], env=environment(0)),
        "controller_node": subprocess.Popen([sys.executable, "-m", "hydraulics_app.run", "controller_node",
                                             "--ros-args", "--params-file", str(config_file("controller.yaml")),
                                             "-p", "scenario:=scenario_pressure.yaml"], env=environment(1)),
    }
    if args.realtime:   # the monitor just below the nodes: above everything else, so that it is not starved
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(max(1, args.realtime - 1)))
    rclpy.init()
    node = rclpy.create_node("loop_benchmark")
    counters = {"sensors": SequenceCounter(), "command": SequenceCounter()}
    diagnostics: dict[str, dict[str, str]] = {}
    measuring = [False]

    def counted(name):
        def callback(msg, info):
            if measuring[0]:
                counters[name].update(info["publication_sequence_number"])
        return callback

    if not args.no_monitor:
        node.create_subscription(JointState, "/hydraulics/sensors", counted("sensors"), SIGNAL_QOS)
        node.create_subscription(JointState, "/hydraulics/command", counted("command"), SIGNAL_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diagnostics.update(
        {s.name: {kv.key: kv.value for kv in s.values} for s in m.status}), DIAGNOSTIC_QOS)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)

    def spin_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if any(p.poll() is not None for p in procs.values()):
                dead = [n for n, p in procs.items() if p.poll() is not None]
                raise RuntimeError(f"{', '.join(dead)} died during the benchmark")
            executor.spin_once(timeout_sec=0.05)

    try:
        spin_for(args.warmup + 5.0)  # start-up (numba cache load) and warm-up
        diagnostics.clear()
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        measuring[0] = True
        t0 = time.monotonic()
        print(f"measuring {args.seconds:.0f} s of the closed loop at 1 kHz ...", flush=True)
        spin_for(args.seconds)
        wall = time.monotonic() - t0
        cpu = {n: 100.0 * (cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
        measuring[0] = False
        spin_for(1.2)  # one more /diagnostics from each node
    finally:
        for p in procs.values():
            p.send_signal(2)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    sim = diagnostics.get("hydraulics_sim: plant", {})
    ctrl = diagnostics.get("hydraulics_ctrl: controller", {})

    def f(d, key):
        return float(d.get(key, "nan"))

    print(f"\n{'':<34}{'sim_node':>12}{'controller_node':>17}")
    rows = [("period jitter median [ms]", f(sim, "jitter_median_ms"), f(ctrl, "jitter_median_ms")),
            ("period jitter p99 [ms]", f(sim, "jitter_p99_ms"), f(ctrl, "jitter_p99_ms")),
            ("period jitter max [ms]", f(sim, "jitter_max_ms"), f(ctrl, "jitter_max_ms")),
            ("compute median [ms]", float("nan"), f(ctrl, "compute_median_ms")),
            ("compute max [ms]", float("nan"), f(ctrl, "compute_max_ms")),
            ("late ticks / overruns", f(sim, "late_ticks"), f(ctrl, "overruns")),
            ("CPU [%]", cpu["sim_node"], cpu["controller_node"])]
    for label, a, b in rows:
        print(f"{label:<34}{a:>12.3f}{b:>17.3f}")
    print(f"\nsensor-to-command latency: median {f(ctrl, 'latency_median_ms'):.3f} ms, "
          f"p99 {f(ctrl, 'latency_p99_ms'):.3f} ms (sample time at the sim -> command published)")
    print(f"lost sensor samples at the controller: {ctrl.get('lost_sensor_messages', '?')} "
          f"of {ctrl.get('sensor_messages', '?')} (whole run)")
    print(f"at the monitor over {wall:.0f} s: sensors {counters['sensors'].received} received, "
          f"{counters['sensors'].lost} lost; commands {counters['command'].received} received, "
          f"{counters['command'].lost} lost")
    print("note: the whole-run figures of the nodes include start-up; a host may pause processes now and then")
    figures = {
        "seconds": round(wall, 1), "monitor": not args.no_monitor, "rt_priority": args.realtime,
        "lost_sensor_samples_at_controller": int(f(ctrl, "lost_sensor_messages")),
        "lost_sensor_msgs_at_monitor": counters["sensors"].lost,
        "lost_command_msgs_at_monitor": counters["command"].lost,
        "sim_jitter_p99_ms": f(sim, "jitter_p99_ms"), "sim_jitter_max_ms": f(sim, "jitter_max_ms"),
        "ctrl_jitter_median_ms": f(ctrl, "jitter_median_ms"), "ctrl_jitter_p99_ms": f(ctrl, "jitter_p99_ms"),
        "ctrl_jitter_max_ms": f(ctrl, "jitter_max_ms"),
        "latency_median_ms": f(ctrl, "latency_median_ms"), "latency_p99_ms": f(ctrl, "latency_p99_ms"),
        "cpu_sim_pct": round(cpu["sim_node"], 1), "cpu_ctrl_pct": round(cpu["controller_node"], 1),
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
