"""Replay a rig (or virtual rig) recording through the sim: the recorded
commands drive the plant the bench file is for (its ``plant`` key, default the EP
bench) open loop on the recording's time base, and the sim's sensor signals are
written beside the recorded ones for comparison.

    ./hil run replay RECORDING(.csv or bag) OUT.csv [--plant-config ep_bench/bench.yaml] [--effects a,b]

The plant runs step by step through its :class:`~hydraulics_sim.plants.Plant` methods,
the code path of the sim node and the virtual rig, so a lockstep recording of either
comes back bit for bit; the bench file's sensor effects are applied (seeded by its
``sensor_seed``). Deterministic: the same recording and configuration give the same output.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from hydraulics_hil.paths import load_yaml
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants import Plant, make_plant, plant_files, plant_of


def load_recording(path: str | Path, signals: str = "ep_bench/signals.yaml") -> dict[str, np.ndarray]:
    """Columns of a recording: a CSV from bag_to_csv, or a rosbag2 bag directory, read on
    the signal table ``signals`` (the plant's)."""
    path = Path(path)
    if path.is_dir():
        from hydraulics_hil.csvio import bag_to_table
        return bag_to_table(path, signals=signals)
    from hydraulics_hil.csvio import read_csv
    return read_csv(path, signals)


def plant_for(config: dict, effects: list[str] | None = None, dt: float = 1e-3,
              source: str = "plant_config") -> tuple[str, Plant]:
    """The plant bench file ``config`` is for (its ``plant`` key, default ``ep_bench``),
    built with ``effects`` on instead of the file's ``enabled_effects`` if given."""
    name = plant_of(config, source)
    params = dict(config, dt=dt)
    if effects is not None:
        params["enabled_effects"] = list(effects)
    return name, make_plant(name, params)


def replay(recording: dict[str, np.ndarray], config: dict, effects: list[str] | None = None,
           source: str = "plant_config") -> dict[str, np.ndarray]:
    """Simulated sensor columns on the recording's samples, from bench file ``config``.

    Row 0 is the plant's initial state; row k+1 follows from the command of row k.

    Raises:
        ValueError: the recording lacks a command signal of the plant, has NaN commands or
            commands outside the plant's signal table, or an irregular time base.
    """
    time = recording["time"]
    dt = np.diff(time)
    if time.size < 3 or not np.allclose(dt, dt[0], rtol=0.01, atol=1e-5):
        raise ValueError(f"recording needs a regular time base (steps {dt.min():.6f}..{dt.max():.6f} s)")
    name, plant = plant_for(config, effects, float(dt[0]), source)
    commands = tuple(plant.command_names)
    missing = [n for n in commands if n not in recording]
    if missing:
        raise ValueError(f"recording lacks the {name} plant's command signals {missing}")
    inputs = np.column_stack([recording[n] for n in commands])[:-1]
    if not np.all(np.isfinite(inputs)):
        bad = sorted({commands[j] for j in np.argwhere(~np.isfinite(inputs))[:, 1]})
        raise ValueError(f"recording has NaN commands in {bad} (a gap in the command topic?)")
    table = load_signal_table(plant_files(name).signals)
    for j, command in enumerate(commands):   # a command no rig takes (e.g. -500 V) is a broken recording
        signal = table.by_name(command)
        outside = np.flatnonzero((inputs[:, j] < signal.minimum) | (inputs[:, j] > signal.maximum))
        if outside.size:
            k = int(outside[0])
            raise ValueError(f"recording's {command} is outside [{signal.minimum:g}, {signal.maximum:g}] "
                             f"{signal.unit} in {outside.size} rows, first at t = {time[k]:.6f} s ({inputs[k, j]:g})")
    plant.reset()
    measured = np.empty((time.size, len(plant.sensor_names)))
    measured[0] = plant.sensors()
    step = float(dt[0])
    for k in range(inputs.shape[0]):
        plant.step(inputs[k], step)
        measured[k + 1] = plant.sensors()
    out = {"time": time.copy()}
    out.update({sensor: measured[:, i] for i, sensor in enumerate(plant.sensor_names)})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    parser.add_argument("recording", help="CSV (bag_to_csv) or rosbag2 bag directory")
    parser.add_argument("output", help="CSV for the simulated signals")
    parser.add_argument("--plant-config", default="ep_bench/bench.yaml",
                        help="bench file; its plant key picks the plant (e.g. fixed_pump_line/bench.yaml)")
    parser.add_argument("--effects", default=None, help="comma-separated effects on (default: the file's)")
    args = parser.parse_args(argv)
    from hydraulics_hil.bag import BagError
    from hydraulics_hil.csvio import fail, write_csv
    from hydraulics_hil.paths import ConfigError
    effects = None if args.effects is None else [e for e in args.effects.split(",") if e]
    try:
        config = load_yaml(args.plant_config)
        signals = plant_files(plant_of(config, args.plant_config)).signals   # the plant's own table
        recording = load_recording(args.recording, signals)
        simulated = replay(recording, config, effects, args.plant_config)
        write_csv(simulated, args.output, signals)
    except (BagError, ConfigError, ValueError, KeyError, OSError) as error:
        return fail("replay", error)
    on = effects if effects is not None else config.get("enabled_effects") or []
    print(f"{args.output}: {simulated['time'].size} samples replayed through the "
          f"{config.get('plant', 'ep_bench')} plant (effects: {', '.join(on) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
