"""The main job (``./hil demo``): start the sim node as its own process, drive it
through a scenario over ROS topics, and print what happened next to what the
physics predicts.

Later issues grow this into the full loop (controller, CAN rig, recording and
the gap report); for now it exercises the sim node end to end.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np
from scipy.optimize import brentq

from hydraulics_hil.paths import config_file, load_yaml

BAR = 1e5


def predicted_pressure(params: dict, omega: float, opening: float, enable: float) -> float:
    """Steady line pressure [Pa]: pump flow = throttle flow (seed 000 Eq. (2)) + relief flow."""
    if enable < 0.5:
        return 0.0
    q = params["displacement_m3_per_rev"] * omega / (2 * math.pi)
    k = params["discharge_coefficient"] * params["load_valve_area_m2"] * opening * math.sqrt(
        2 / params["density_kg_m3"])
    pc, g = params["relief_crack_pa"], params["relief_gradient_m3_s_pa"]
    balance = lambda p: q - k * math.sqrt(p) - g * max(p - pc, 0.0)  # noqa: E731
    return brentq(balance, 0.0, pc + q / g + 1.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./hil demo", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="demo_scenario.yaml", help="scenario file")
    args = parser.parse_args(argv)

    import rclpy
    from sensor_msgs.msg import JointState

    from hydraulics_hil.ros import SIGNAL_QOS, signal_message

    scenario = load_yaml(args.scenario)
    params = load_yaml(scenario["plant_config"])
    print(f"hydraulics_hil demo: scenario {config_file(args.scenario)}")
    print(f"  isolation: {os.environ.get('HIL_ISOLATION', 'none')}, ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}")
    sim = subprocess.Popen([sys.executable, "-m", "hydraulics_hil.run", "sim_node", "--ros-args",
                            "--params-file", str(config_file("sim_node.yaml")),
                            "-p", f"plant_config:={scenario['plant_config']}"])
    rclpy.init()
    node = rclpy.create_node("hydraulics_demo")
    received: list[tuple[int, dict[str, float]]] = []
    node.create_subscription(JointState, "/hydraulics/sensors",
                             lambda m, info: received.append((info["publication_sequence_number"],
                                                              dict(zip(m.name, m.position)))), SIGNAL_QOS)
    publisher = node.create_publisher(JointState, "/hydraulics/command", SIGNAL_QOS)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    command_names = ("drive_speed_setpoint", "load_valve_opening", "enable")
    rows = []
    try:
        deadline = time.monotonic() + 30
        while not received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not received:
            print("the sim node published nothing within 30 s", file=sys.stderr)
            return 1
        print(f"  sim node up (pid {sim.pid}); running {len(scenario['phases'])} phases\n")
        for phase in scenario["phases"]:
            values = [float(phase[n]) for n in command_names]
            start = len(received)
            end_time = time.monotonic() + float(phase["duration_s"])
            next_send = 0.0
            while time.monotonic() < end_time:
                if time.monotonic() >= next_send:  # command at 100 Hz
                    publisher.publish(signal_message(command_names, values, node.get_clock().now().to_msg()))
                    next_send = time.monotonic() + 0.01
                executor.spin_once(timeout_sec=0.002)
            last = received[-1][1]
            rows.append((phase["name"], *values, last["pump_pressure"],
                         predicted_pressure(params, *values), last["pump_flow"], len(received) - start))
    finally:
        sim.send_signal(2)
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    print(f"{'phase':<14}{'speed rad/s':>12}{'opening':>9}{'enable':>7}{'p sim bar':>11}"
          f"{'p theory bar':>14}{'error %':>9}{'Q l/min':>9}{'samples':>9}")
    worst = 0.0
    for name, omega, opening, enable, p, p_theory, q, n in rows:
        error = 100 * (p - p_theory) / p_theory if p_theory > 0 else 0.0
        worst = max(worst, abs(error))
        print(f"{name:<14}{omega:>12.2f}{opening:>9.2f}{enable:>7.0f}{p / BAR:>11.2f}{p_theory / BAR:>14.2f}"
              f"{error:>9.2f}{q * 6e4:>9.1f}{n:>9d}")
    seq = np.array([s for s, _ in received])
    lost = int(np.sum(np.diff(seq) - 1))
    seconds = sum(float(p["duration_s"]) for p in scenario["phases"])
    print(f"\n{len(received)} sensor messages in {seconds:.1f} s of scenario "
          f"({len(received) / seconds:.0f} /s), {lost} lost; worst steady-state pressure error "
          f"{worst:.2f} % against the closed-form balance (theory: throttle, seed 000 Eq. (2), plus relief)")
    return 0 if lost == 0 and worst < 1.0 and sim.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
