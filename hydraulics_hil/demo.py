"""The main job (``./hil demo``): the closed loop of the EP pump bench.

Starts the sim node (EP pump bench, seed 002) and the controller node
(model-based pressure control: flow feed-forward in the spirit of seed 001 over
the inverse-EP-map angle loop) as separate processes, runs the pressure
scenario in lockstep (deterministic, as fast as the two processes answer each
other), watches the topics from this process, and prints per phase how well
the pressure is held. With ``--controller pid`` the baseline runs instead.
Later issues add the CAN rig, recording and the gap report.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np

from hydraulics_ctrl.loop import load_phases
from hydraulics_hil.paths import config_file, load_yaml

BAR = 1e5
PERIOD_S = 1e-3


def start(exe: str, *ros_args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hydraulics_hil.run", exe, "--ros-args", *ros_args])


def stop(process: subprocess.Popen) -> int:
    if process.poll() is None:
        process.send_signal(2)
    try:
        return process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./hil demo", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenario_pressure.yaml", help="controller scenario file")
    parser.add_argument("--controller", default="model", choices=("model", "pid"))
    args = parser.parse_args(argv)

    import rclpy
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import SIGNAL_QOS

    phases = load_phases(load_yaml(args.scenario))
    duration = sum(p.duration_s for p in phases)
    bench = load_yaml("bench_ep.yaml")
    print("hydraulics_hil demo: closed-loop pressure control of the EP pump bench")
    print(f"  scenario {config_file(args.scenario)} ({duration:.0f} s), controller: {args.controller}")
    print(f"  bench {config_file('bench_ep.yaml')}, effects on: {', '.join(bench.get('enabled_effects', []))}")
    print(f"  isolation: {os.environ.get('HIL_ISOLATION', 'none')}, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}")
    sim = start("sim_node", "-p", "lockstep:=true")
    ctrl = start("controller_node", "--params-file", str(config_file("controller.yaml")),
                 "-p", f"scenario:={args.scenario}", "-p", "lockstep:=true", "-p", f"controller:={args.controller}")
    rclpy.init()
    node = rclpy.create_node("hydraulics_demo")
    samples: dict[int, dict[str, float]] = {}

    def on_sensors(msg: JointState) -> None:
        k = round((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) / PERIOD_S)
        samples[k] = dict(zip(msg.name, msg.position))

    node.create_subscription(JointState, "/hydraulics/sensors", on_sensors, SIGNAL_QOS)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    wall_start = time.monotonic()
    last_report = 0.0
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and (not samples or max(samples) * PERIOD_S < duration):
            if sim.poll() is not None or ctrl.poll() is not None:
                print("a node died: sim_node" if sim.poll() is not None else "a node died: controller_node",
                      file=sys.stderr)
                return 1
            executor.spin_once(timeout_sec=0.05)
            if samples and time.monotonic() - last_report > 2.0:
                last_report = time.monotonic()
                print(f"  ... sim time {max(samples) * PERIOD_S:5.1f} s of {duration:.0f} s", flush=True)
        if not samples or max(samples) * PERIOD_S < duration:
            print("the loop did not finish the scenario within 300 s", file=sys.stderr)
            return 1
    finally:
        codes = stop(ctrl), stop(sim)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    wall = time.monotonic() - wall_start
    steps = np.array(sorted(samples))
    t = steps * PERIOD_S
    pressure = np.array([samples[k]["pump_pressure"] for k in steps])
    tan_max = math.tan(bench["parameters"]["swash_max_angle"])
    alpha = np.tan([samples[k]["swash_angle"] for k in steps]) / tan_max
    flow = np.array([samples[k]["pump_flow"] for k in steps])
    print(f"\n{'phase':<7}{'time s':>12}{'set bar':>9}{'load':>6}{'p mean bar':>12}{'band MPa':>10}"
          f"{'alpha':>7}{'Q l/min':>9}")
    begin, worst = 0.0, 0.0
    for i, phase in enumerate(phases, 1):
        end = begin + phase.duration_s
        window = (t >= end - 0.5) & (t < end)
        target = phase.values["pressure_setpoint"]
        band = float(np.max(np.abs(pressure[window] - target)))
        worst = max(worst, band)
        print(f"{i:<7}{begin:>5.1f}-{end:<6.1f}{target / BAR:>9.1f}{phase.values.get('load_valve_opening', 0):>6.2f}"
              f"{np.mean(pressure[window]) / BAR:>12.2f}{band / 1e6:>10.4f}{np.mean(alpha[window]):>7.3f}"
              f"{np.mean(flow[window]) * 6e4:>9.1f}")
        begin = end
    print(f"\n{steps.size} of {steps[-1] + 1} samples seen, {duration:.0f} s of sim time in {wall:.1f} s wall "
          f"(lockstep, {steps[-1] / wall:.0f} steps/s across the two processes).")
    print(f"pressure band over the settled windows (last 0.5 s of each phase): +-{worst / 1e6:.4f} MPa "
          f"(seed 001 reports +-0.12 MPa with PID and +-0.037 MPa with its compensation)")
    return 0 if codes == (0, 0) else 1


if __name__ == "__main__":
    sys.exit(main())
