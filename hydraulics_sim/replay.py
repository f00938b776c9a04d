"""Replay a rig (or virtual rig) recording through the sim: the recorded
commands drive the bench model open loop on the recording's time base, and the
sim's sensor signals are written beside the recorded ones for comparison.

    ./hil run replay RECORDING(.csv or bag) OUT.csv [--plant-config bench_ep.yaml] [--effects a,b]

Deterministic: the same recording and configuration give the same output.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from hydraulics_hil.paths import load_yaml
from hydraulics_sim.plants.ep_bench.bench import Bench
from hydraulics_sim.plants.ep_bench.layout import INPUTS
from hydraulics_sim.sensors import SensorModel


def load_recording(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a recording: a CSV from bag_to_csv, or a rosbag2 bag directory."""
    path = Path(path)
    if path.is_dir():
        from hydraulics_hil.csvio import bag_to_table
        return bag_to_table(path)
    from hydraulics_hil.csvio import read_csv
    return read_csv(path)


def replay(recording: dict[str, np.ndarray], bench: Bench) -> dict[str, np.ndarray]:
    """Simulated sensor columns on the recording's samples.

    Row 0 is the bench's initial state; row k+1 follows from the command of row k.

    Raises:
        ValueError: the recording lacks a command signal, has NaN commands, or an irregular time base.
    """
    missing = [n for n in INPUTS if n not in recording]
    if missing:
        raise ValueError(f"recording lacks the command signals {missing}")
    time = recording["time"]
    dt = np.diff(time)
    if time.size < 3 or not np.allclose(dt, dt[0], rtol=0.01, atol=1e-5):
        raise ValueError(f"recording needs a regular time base (steps {dt.min():.6f}..{dt.max():.6f} s)")
    inputs = np.column_stack([recording[n] for n in INPUTS])[:-1]
    if not np.all(np.isfinite(inputs)):
        bad = sorted({INPUTS[j] for j in np.argwhere(~np.isfinite(inputs))[:, 1]})
        raise ValueError(f"recording has NaN commands in {bad} (a gap in the command topic?)")
    from hydraulics_hil.signals import load_signal_table
    table = load_signal_table()
    for j, name in enumerate(INPUTS):   # a command no rig takes (e.g. -500 V) is a broken recording
        signal = table.by_name(name)
        outside = np.flatnonzero((inputs[:, j] < signal.minimum) | (inputs[:, j] > signal.maximum))
        if outside.size:
            k = int(outside[0])
            raise ValueError(f"recording's {name} is outside [{signal.minimum:g}, {signal.maximum:g}] {signal.unit} "
                             f"in {outside.size} rows, first at t = {time[k]:.6f} s ({inputs[k, j]:g})")
    result = bench.simulate(inputs, dt=float(dt[0]))
    sensors = SensorModel({}, float(dt[0]))
    initial = np.zeros((1, result.outputs.shape[1]))
    from hydraulics_sim.plants.ep_bench import model as ep_bench
    scratch = np.empty(ep_bench.OUT_WIDTH)
    ep_bench.outputs(bench.initial_state(), inputs[0], bench.parameter_vector(), scratch)
    initial[0] = scratch[:ep_bench.N_OUTPUTS]
    measured = sensors.measure(np.vstack([initial, result.outputs]))
    out = {"time": time.copy()}
    out.update({name: measured[:, i] for i, name in enumerate(sensors.names)})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    parser.add_argument("recording", help="CSV (bag_to_csv) or rosbag2 bag directory")
    parser.add_argument("output", help="CSV for the simulated signals")
    parser.add_argument("--plant-config", default="bench_ep.yaml")
    parser.add_argument("--effects", default=None, help="comma-separated effects on (default: the file's)")
    args = parser.parse_args(argv)
    from hydraulics_hil.bag import BagError
    from hydraulics_hil.csvio import fail, write_csv
    from hydraulics_hil.paths import ConfigError
    effects = None if args.effects is None else [e for e in args.effects.split(",") if e]
    try:
        bench = Bench.from_mapping(load_yaml(args.plant_config), args.plant_config, effects=effects)
        recording = load_recording(args.recording)
        simulated = replay(recording, bench)
        write_csv(simulated, args.output)
    except (BagError, ConfigError, ValueError, OSError) as error:
        return fail("replay", error)
    print(f"{args.output}: {simulated['time'].size} samples replayed through the {bench.model} model "
          f"(effects: {', '.join(bench.enabled) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
