"""``./hil bench NAME``: the project's benchmarks. Each prints a readable table
and ends with one line of JSON holding its figures (units in the key names)."""
from __future__ import annotations

import importlib
import sys

BENCHMARKS = {
    "sim": ("hydraulics_app.benchmarks.sim", "plant solver: real-time factors, batch throughput, solve_ivp ratio"),
    "loop": ("hydraulics_app.benchmarks.loop", "closed loop sim + controller at 1 kHz: loss, jitter, latency, CPU"),
    "can": ("hydraulics_app.benchmarks.can", "CAN bridge under load on udp_multicast: frames/s, loss, CAN-to-topic latency, CPU"),
    "recorder": ("hydraulics_app.benchmarks.recorder", "recorder over a long 1 kHz run: lost samples, parts, size (default 600 s)"),
    "faults": ("hydraulics_app.benchmarks.faults", "fault injection on running nodes: time to the safe state, p99 (CPU hog)"),
    "espcs": ("hydraulics_app.benchmarks.espcs", "servo pump (seed 001) pressure control: PID vs compound, nominal and worn pump"),
    "drive-train": ("hydraulics_app.benchmarks.drive_train", "seed 002 drive train wheel-torque control: cascade PID vs model-based on a driver cycle"),
    "excavator": ("hydraulics_app.benchmarks.excavator", "seed 000 excavator: Table 2 duty cycle, margins, stall on the PC, plots, RTF"),
    "diagnosis": ("hydraulics_app.benchmarks.diagnosis", "blinded gap diagnosis: recordings with hidden effects, accuracy, shrink, speed"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("list", "-h", "--help") or argv[0] not in BENCHMARKS:
        print("usage: ./hil bench NAME [args]\n\nbenchmarks:")
        for name, (_module, text) in BENCHMARKS.items():
            print(f"  {name:<8} {text}")
        return 0 if argv and argv[0] in ("list", "-h", "--help") else 2
    return importlib.import_module(BENCHMARKS[argv[0]][0]).main(argv[1:])


if __name__ == "__main__":
    sys.exit(main())
