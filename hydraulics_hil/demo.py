"""The main job (``./hil demo``): start the sim node (EP pump bench) as its own
process, drive it through a scenario over ROS topics, and print what the bench
did next to what the physics predicts.

Predictions: the EP map of seed 002 (15), ``c_fb r_fb sin(phi) = k_m i - F_0``,
gives the swash angle from the measured coil current; the orifice law of seed
000 (2) gives the line pressure from the measured pump flow at steady state.
Later issues grow this into the full loop (controller, CAN rig, recording and
the gap report).
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np

from hydraulics_hil.paths import config_file, load_yaml
from hydraulics_sim.models.layout import INPUTS

BAR = 1e5


def ep_map_alpha(bench: dict, current: float) -> float:
    """Normalised displacement from seed 002 (15) [1]."""
    p = bench["parameters"]
    f0 = (bench.get("effects", {}).get("feedback_offset", {}).get("feedback_offset_force", 0.0)
          if "feedback_offset" in bench.get("enabled_effects", []) else 0.0)
    s = (p["magnet_force_gain"] * current - f0) / (p["feedback_spring_rate"] * p["feedback_radius"])
    phi = min(max(math.asin(min(max(s, -1.0), 1.0)), p["swash_min_angle"]), p["swash_max_angle"])
    return math.tan(phi) / math.tan(p["swash_max_angle"])


def orifice_pressure(bench: dict, flow: float, opening: float) -> float:
    """Line pressure at which the load valve passes ``flow``, seed 000 (2) [Pa]."""
    p = bench["parameters"]
    area = p["load_valve_discharge_coefficient"] * p["load_valve_area"] * opening
    return p["density"] / 2 * (flow / area) ** 2 if area > 0 else float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./hil demo", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="demo_scenario.yaml", help="scenario file")
    args = parser.parse_args(argv)

    import rclpy
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import SIGNAL_QOS, signal_message

    scenario = load_yaml(args.scenario)
    bench = load_yaml(scenario["plant_config"])
    print(f"hydraulics_hil demo: scenario {config_file(args.scenario)}")
    print(f"  bench {config_file(scenario['plant_config'])} ({bench.get('model', 'detailed')} model, effects on: "
          f"{', '.join(bench.get('enabled_effects', [])) or 'none'})")
    print(f"  isolation: {os.environ.get('HIL_ISOLATION', 'none')}, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}")
    sim = subprocess.Popen([sys.executable, "-m", "hydraulics_hil.run", "sim_node", "--ros-args",
                            "--params-file", str(config_file("sim_node.yaml")),
                            "-p", f"plant:={scenario['plant']}", "-p", f"plant_config:={scenario['plant_config']}"])
    rclpy.init()
    node = rclpy.create_node("hydraulics_demo")
    received: list[tuple[int, dict[str, float]]] = []
    node.create_subscription(JointState, "/hydraulics/sensors",
                             lambda m, info: received.append((info["publication_sequence_number"],
                                                              dict(zip(m.name, m.position)))), SIGNAL_QOS)
    publisher = node.create_publisher(JointState, "/hydraulics/command", SIGNAL_QOS)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    rows = []
    try:
        deadline = time.monotonic() + 60
        while not received and time.monotonic() < deadline and sim.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        if not received:
            print("the sim node published nothing within 60 s", file=sys.stderr)
            return 1
        print(f"  sim node up (pid {sim.pid}); running {len(scenario['phases'])} phases\n")
        for phase in scenario["phases"]:
            values = [float(phase[n]) for n in INPUTS]
            start = len(received)
            end_time = time.monotonic() + float(phase["duration_s"])
            next_send = 0.0
            while time.monotonic() < end_time:
                if time.monotonic() >= next_send:  # commands at 100 Hz
                    publisher.publish(signal_message(INPUTS, values, node.get_clock().now().to_msg()))
                    next_send = time.monotonic() + 0.01
                executor.spin_once(timeout_sec=0.002)
            tail = [v for _, v in received[-100:]]  # last 0.1 s of the phase
            mean = {k: float(np.mean([v[k] for v in tail])) for k in tail[0]}
            rows.append((phase["name"], dict(zip(INPUTS, values)), mean, len(received) - start))
    finally:
        sim.send_signal(2)
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    alpha_of = lambda phi: math.tan(phi) / math.tan(bench["parameters"]["swash_max_angle"])  # noqa: E731
    print(f"{'phase':<14}{'u V':>6}{'i A':>7}{'alpha':>8}{'EP map':>8}{'p bar':>9}{'orifice':>9}"
          f"{'Q l/min':>9}{'x_cyl mm':>10}{'samples':>9}")
    worst_alpha = worst_p = 0.0
    for name, command, m, n in rows:
        alpha = alpha_of(m["swash_angle"])
        theory = ep_map_alpha(bench, m["coil_current"])
        p_theory = orifice_pressure(bench, m["load_flow"], command["load_valve_opening"])
        steady = command["enable"] >= 0.5 and command["directional_valve"] == 0.0
        if steady and 0.05 < theory < 0.95 and m["pump_pressure"] > 20 * BAR:
            worst_alpha = max(worst_alpha, abs(alpha - theory))
        if steady and m["pump_pressure"] > 5 * BAR:
            worst_p = max(worst_p, abs(m["pump_pressure"] - p_theory) / m["pump_pressure"])
        print(f"{name:<14}{command['valve_voltage']:>6.1f}{m['coil_current']:>7.3f}{alpha:>8.3f}{theory:>8.3f}"
              f"{m['pump_pressure'] / BAR:>9.1f}{p_theory / BAR:>9.1f}{m['pump_flow'] * 6e4:>9.1f}"
              f"{m['cylinder_position'] * 1e3:>10.1f}{n:>9d}")
    seq = np.array([s for s, _ in received])
    lost = int(np.sum(np.diff(seq) - 1))
    seconds = sum(float(p["duration_s"]) for p in scenario["phases"])
    print(f"\n{len(received)} sensor messages in {seconds:.1f} s ({len(received) / seconds:.0f} /s), {lost} lost.")
    print(f"EP map (seed 002 (15)) vs measured displacement, steady phases: worst {100 * worst_alpha:.1f} % of full stroke")
    print(f"orifice law (seed 000 (2)) vs measured pressure at the measured flow: worst {100 * worst_p:.2f} %")
    return 0 if lost == 0 and sim.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
