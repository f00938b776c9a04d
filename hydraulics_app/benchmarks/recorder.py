"""``./hil bench recorder``: the recorder over a long real-time run at the default rates.

Starts the recorder with its default 5 s parts, then the sim node and the
controller node (1 kHz sensors and commands, as ``./hil launch sim``), lets them run
for ``--seconds`` (default 600), stops the recorder with SIGINT, and checks the
bag: every sensor sample the sim published is in it (the sim's 1 ms sample
stamps run on without a hole), every command the controller says it published
is in it (its own cycle count on /diagnostics), bag size, parts, write rate.

    ./hil bench recorder [--seconds 600]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hydraulics_hil.loopstats import sample_indices
from hydraulics_app.processes import NodeProcess
from hydraulics_hil.paths import config_file

STARTUP_STEPS = 1000  # the first second of a bag at 1 kHz: subscription matching, not counted as loss


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def commands_against_controller(command_stamps_ns, fences, startup_ns: int = 0) -> tuple[int, int]:
    """Commands in the bag against the controller's own count: between two of its
    ``/diagnostics`` in the bag, the commands recorded with a stamp in that span, and the
    rise of the ``cycles`` it reports (one command per cycle). The controller stamps both
    with its clock from its one executor thread, so the two must be equal.
    ``fences``: ``(stamp [ns], cycles)`` of its diagnostics. The span runs from the first
    fence ``startup_ns`` after the first command in the bag (the command subscription may
    match later than the diagnostics one: the same start-up allowance as the sensor
    samples') to the last fence not after the last command (two topics' messages taken in
    the same moment are not ordered by stamp). Returns ``(recorded, published)``."""
    stamps = np.asarray(command_stamps_ns, dtype=np.int64)
    inside = [f for f in fences if stamps.size and stamps[0] + startup_ns <= f[0] <= stamps[-1]]
    if len(inside) < 2:
        raise RuntimeError(f"fewer than two controller diagnostics in the bag within its commands "
                           f"({len(fences)} diagnostics, {stamps.size} commands): cannot count them")
    (t0, c0), (t1, c1) = inside[0], inside[-1]
    return int(np.count_nonzero((stamps > t0) & (stamps <= t1))), c1 - c0


def run(seconds: float, bag: Path | None = None, progress: bool = True) -> dict:
    """Record sim + controller at 1 kHz for ``seconds``; return the figures."""
    from rosbags.typesys import Stores, get_typestore

    from hydraulics_hil.bag import bag_parts, read_raw

    typestore = get_typestore(Stores.ROS2_JAZZY)
    bag = bag or Path(tempfile.mkdtemp(prefix="bench_recorder_")) / "run"
    # the recorder first (its readers exist before the streams start), then the loop; the
    # time runs from the sim's first tick on
    recorder = NodeProcess("recorder", params={"output": bag})
    recorder.wait_for("recording ")
    sim = NodeProcess("sim_node", params_file=str(config_file("sim_node.yaml")))
    ctrl = NodeProcess("controller_node", params_file=str(config_file("controller.yaml")),
                       params={"scenario": "scenario_pressure.yaml"})
    sim.wait_for("plant ")
    ctrl.wait_for(" control at ")
    started = time.monotonic()
    while time.monotonic() - started < seconds:
        time.sleep(min(10.0, seconds - (time.monotonic() - started)))
        if progress:
            print(f"\r  recording: {time.monotonic() - started:5.0f} of {seconds:.0f} s", end="", file=sys.stderr,
                  flush=True)
    if progress:
        print(file=sys.stderr)
    stop_ns = time.time_ns()
    code = recorder.stop(timeout=60)
    for node in (ctrl, sim):
        node.stop(timeout=30)
    types = {"/hydraulics/sensors": "sensor_msgs/msg/JointState", "/hydraulics/command": "sensor_msgs/msg/JointState",
             "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    stamps: dict[str, list[int]] = {topic: [] for topic in types}
    fences = []   # the controller's (stamp, cycles) from /diagnostics
    sim_dropped, sim_lag_ns = 0, 0   # steps the sim gave up after stalls, and its lag (its last report)
    for topic, _type, _t, raw in read_raw(bag, list(types)):
        msg = typestore.deserialize_cdr(raw, types[topic])
        stamps[topic].append(stamp_ns(msg))
        if topic == "/diagnostics":
            fences += [(stamp_ns(msg), int({kv.key: kv.value for kv in status.values}["cycles"]))
                       for status in msg.status if status.name == "hydraulics_ctrl: controller"]
            for status in msg.status:
                if status.name == "hydraulics_sim: plant":
                    values = {kv.key: kv.value for kv in status.values}
                    sim_dropped = int(values["dropped_steps"])
                    sim_lag_ns = round(float(values["behind_wall_clock_s"]) * 1e9)
    steps = sample_indices(stamps["/hydraulics/sensors"])
    commands = len(stamps["/hydraulics/command"])
    command_stamps = np.sort(np.asarray(stamps["/hydraulics/command"], dtype=np.int64))
    recorded, published = commands_against_controller(command_stamps, fences, STARTUP_STEPS * 1_000_000)
    # the first second of the bag is the recorder's subscription matching the running
    # stream: once (CI, 1 of ~6 runs) its first sample came 0.41 s old, then the stream
    # 130 samples later; counted apart, as a start-up gap, not as a loss of the recording
    settled = steps >= steps[0] + STARTUP_STEPS
    startup_gap = int(STARTUP_STEPS - np.unique(steps[~settled]).size) if settled.any() else 0
    tail = steps[settled]
    missing = int(tail[-1] - (steps[0] + STARTUP_STEPS) + 1 - np.unique(tail).size) if tail.size else 0
    # where they are missing: one long hole is a stall of the recorder, many short ones a
    # reader that cannot keep up
    jumps = np.diff(np.unique(tail)) - 1 if tail.size else np.zeros(0, dtype=np.int64)
    holes = jumps[jumps > 0]
    size = sum(f.stat().st_size for f in bag.rglob("*") if f.is_file())
    span = (steps[-1] - steps[0]) * 1e-3
    return {"seconds": seconds, "span_s": round(span, 1), "sensor_samples": int(steps.size),
            "lost_sensor_samples": missing, "sensor_holes": int(holes.size),
            "largest_sensor_hole_samples": int(holes.max()) if holes.size else 0,
            "startup_gap_samples": startup_gap, "command_msgs": commands,
            "commands_published_in_span": published, "commands_recorded_in_span": recorded,
            "lost_command_msgs": published - recorded, "parts": len(bag_parts(bag)),
            "bag_mb": round(size / 1e6, 1), "write_rate_msg_s": round((steps.size + commands) / max(span, 1e-9)),
            # what the recorder took after the stop request: the bag reaches it (negative: short of
            # it). The sim's stamps are its simulated time: after stalls longer than its catch-up
            # they lag the wall clock by the steps it dropped (a run beside a full test suite:
            # stalls of 3.4 s, 9274 dropped, -7274 ms uncorrected), so they are compared on its time
            "sim_dropped_steps": sim_dropped,
            "sensors_after_stop_ms": round((max(stamps["/hydraulics/sensors"]) + sim_lag_ns - stop_ns) * 1e-6, 1),
            "commands_after_stop_ms": round((int(command_stamps[-1]) - stop_ns) * 1e-6, 1),
            "recorder_exit": code, "bag": str(bag)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench recorder", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0)
    args = parser.parse_args(argv)
    f = run(args.seconds)
    rows = [("recorded span [s]", f["span_s"]), ("sensor samples in the bag", f["sensor_samples"]),
            ("sensor samples missing (stamp holes after the first second)", f["lost_sensor_samples"]),
            ("  in holes", f["sensor_holes"]), ("  largest hole [samples]", f["largest_sensor_hole_samples"]),
            ("  missing in the first second (the subscription matching)", f["startup_gap_samples"]),
            ("command messages", f["command_msgs"]),
            ("commands the controller published (between its first and last diagnostics)",
             f["commands_published_in_span"]),
            ("  of them in the bag", f["commands_recorded_in_span"]),
            ("steps the sim dropped (stalls longer than its catch-up)", f["sim_dropped_steps"]),
            ("sensor stamps reach past the stop request (on the sim's time) by [ms]", f["sensors_after_stop_ms"]),
            ("command stamps reach past the stop request by [ms]", f["commands_after_stop_ms"]),
            ("parts", f["parts"]), ("bag size [MB]", f["bag_mb"]), ("write rate [msg/s]", f["write_rate_msg_s"]),
            ("recorder exit status", f["recorder_exit"])]
    print(f"recorder benchmark: sim + controller at 1 kHz, {args.seconds:.0f} s, bag {f['bag']}\n")
    for name, value in rows:
        print(f"  {name:<76} {value:>10}")
    print(json.dumps({k: v for k, v in f.items() if k != "bag"}))
    return 0 if f["lost_sensor_samples"] == 0 and f["lost_command_msgs"] == 0 and f["recorder_exit"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
