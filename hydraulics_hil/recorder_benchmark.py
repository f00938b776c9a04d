"""``./hil bench recorder``: the recorder over a long real-time run at the default rates.

Starts the sim node and the controller node (1 kHz sensors and commands, as
``./hil launch sim``) and the recorder with its default 5 s parts, lets them run
for ``--seconds`` (default 600), stops the recorder with SIGINT, and checks the
bag: every sensor sample the sim published is in it (the sim's 1 ms sample
stamps run on without a hole), commands counted against samples, bag size,
parts, write rate.

    ./hil bench recorder [--seconds 600]
"""
from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hydraulics_hil.paths import config_file


def _start(exe: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hydraulics_hil.run", exe, *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench recorder", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0)
    args = parser.parse_args(argv)
    from rosbags.typesys import Stores, get_typestore

    from hydraulics_hil.bag import bag_parts, read_raw

    typestore = get_typestore(Stores.ROS2_JAZZY)
    bag = Path(tempfile.mkdtemp(prefix="bench_recorder_")) / "run"
    sim = _start("sim_node", "--ros-args", "--params-file", str(config_file("sim_node.yaml")))
    ctrl = _start("controller_node", "--ros-args", "--params-file", str(config_file("controller.yaml")),
                  "-p", "scenario:=scenario_pressure.yaml")
    time.sleep(3.0)
    recorder = _start("recorder", "--ros-args", "-p", f"output:={bag}")
    started = time.monotonic()
    while time.monotonic() - started < args.seconds:
        time.sleep(min(10.0, args.seconds - (time.monotonic() - started)))
        print(f"\r  recording: {time.monotonic() - started:5.0f} of {args.seconds:.0f} s", end="", file=sys.stderr,
              flush=True)
    print(file=sys.stderr)
    recorder.send_signal(signal.SIGINT)
    code = recorder.wait(timeout=60)
    for process in (ctrl, sim):
        process.send_signal(signal.SIGINT)
        process.wait(timeout=30)
    steps, commands = [], 0
    for topic, _type, _t, raw in read_raw(bag, ["/hydraulics/sensors", "/hydraulics/command"]):
        if topic == "/hydraulics/sensors":
            stamp = typestore.deserialize_cdr(raw, "sensor_msgs/msg/JointState").header.stamp
            steps.append(round((stamp.sec + stamp.nanosec * 1e-9) * 1000))
        else:
            commands += 1
    steps = np.array(steps)
    missing = int(steps[-1] - steps[0] + 1 - np.unique(steps).size)
    size = sum(f.stat().st_size for f in bag.rglob("*") if f.is_file())
    span = (steps[-1] - steps[0]) * 1e-3
    rows = [("recorded span [s]", f"{span:.1f}"), ("sensor samples in the bag", f"{steps.size}"),
            ("sensor samples missing (stamp holes)", f"{missing}"), ("command messages", f"{commands}"),
            ("commands per sensor sample", f"{commands / max(steps.size, 1):.4f}"),
            ("parts", f"{len(bag_parts(bag))}"), ("bag size [MB]", f"{size / 1e6:.1f}"),
            ("write rate [msg/s]", f"{(steps.size + commands) / max(span, 1e-9):.0f}"),
            ("recorder exit status", f"{code}")]
    print(f"recorder benchmark: sim + controller at 1 kHz, {args.seconds:.0f} s, bag {bag}\n")
    for name, value in rows:
        print(f"  {name:<38} {value:>12}")
    print(json.dumps({"seconds": args.seconds, "span_s": round(span, 1), "sensor_samples": int(steps.size),
                      "lost_sensor_samples": missing, "command_msgs": commands, "parts": len(bag_parts(bag)),
                      "bag_mb": round(size / 1e6, 1), "recorder_exit": code}))
    return 0 if missing == 0 and code == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
