"""Recordings from the virtual rig with hidden effects, for the blinded
benchmark of the gap diagnosis.

Each case runs the :class:`~hydraulics_can.virtual_rig.VirtualRig` (the plant of
hydraulics_sim with the case's effects switched on, sensor noise on every case)
behind config/rig.dbc on a python-can ``virtual`` bus, with a host that sends
the open-loop identification sequence of
:func:`hydraulics_sim.scenarios.identification` as command frames (counter and
CRC) and decodes the sensor frames, so every recorded value went through the
protocol's scaling. It writes one CSV per case (the format ``bag_to_csv``
writes) and the answer key to a *separate* file that only the scorer reads.

    ./hil run rig_recordings OUT_DIR --cases 30 --duration 24 --seed 1

Row k of a CSV: the sensor frames the rig sent after cycle k and the command it
applies in cycle k+1 (the csvio convention: command of row k drives k -> k+1),
as a CAN logger sees it: decoded from the frame, at the DBC's resolution. (With
spool friction the plant is so sensitive that the 1 mV rounding of the valve
voltage moves the swash angle by up to 0.06 rad within seconds; the recorded
command must be the one the rig applied.)
"""
from __future__ import annotations

import argparse
import json
import sys
import uuid
from pathlib import Path

import can
import numpy as np

from hydraulics_can.protocol import HOST_ARM, RigProtocol
from hydraulics_can.virtual_rig import VirtualRig
from hydraulics_hil.csvio import fail, write_csv
from hydraulics_hil.paths import ConfigError, load_yaml
from hydraulics_sim import scenarios
from hydraulics_sim.plants.ep_bench.layout import INPUTS
from hydraulics_sim.plants import make_plant

# effect types hidden in the cases: every model effect of the registry (sensor effects are
# the alignment's and the noise floor's business, not candidates)
HIDDEN_TYPES = ("spool_friction", "swash_friction", "valve_deadband", "volumetric_loss", "torque_loss",
                "flow_forces", "feedback_offset", "entrained_air", "cylinder_friction", "cylinder_leakage",
                "drive_speed_ripple")
MAGNITUDE = (0.5, 2.0)          # x the bench file's magnitude, log-uniform
NOISE_STD = (0.0005, 0.002)     # relative sensor noise (x signal range of the table), uniform


def plan_cases(n_cases: int, seed: int) -> list[dict]:
    """Case list: about 1/8 without hidden effect, 1/5 with two, the rest one effect,
    every type used; magnitudes and noise random."""
    rng = np.random.default_rng(seed)
    n_none = max(1, round(n_cases / 8)) if n_cases >= 3 else 0
    n_two = max(1, round(n_cases / 5)) if n_cases >= 3 else 0
    n_one = n_cases - n_none - n_two
    effects: list[list[str]] = [[]] * n_none
    effects += [[HIDDEN_TYPES[i % len(HIDDEN_TYPES)]] for i in range(n_one)]
    for _ in range(n_two):
        effects.append(sorted(rng.choice(HIDDEN_TYPES, 2, replace=False).tolist()))
    order = rng.permutation(len(effects))
    cases = []
    for k, i in enumerate(order):
        hidden = effects[i]
        cases.append({"case": f"case_{k:02d}_{int(rng.integers(0, 16 ** 6)):06x}",
                      "effects": {name: float(np.exp(rng.uniform(*np.log(MAGNITUDE)))) for name in hidden},
                      "noise_relative_std": float(rng.uniform(*NOISE_STD)),
                      "scenario_seed": int(rng.integers(0, 2**31)), "noise_seed": int(rng.integers(0, 2**31))})
    return cases


def rig_config(base: dict, case: dict) -> dict:
    """The virtual rig's bench file for a case: the hidden effects at their scaled
    magnitudes plus sensor noise; everything else as the nominal file."""
    config = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    config["effects"] = {k: dict(v) for k, v in (base.get("effects") or {}).items()}
    for name, scale in case["effects"].items():
        config["effects"][name] = {k: scale * float(v) for k, v in config["effects"][name].items()}
    config["effects"]["sensor_noise"] = {"relative_std": case["noise_relative_std"]}
    config["enabled_effects"] = sorted(case["effects"]) + ["sensor_noise"]
    config["sensor_seed"] = case["noise_seed"]
    return config


def record_case(config: dict, inputs: np.ndarray, dt: float = 1e-3, channel: str | None = None) -> dict[str, np.ndarray]:
    """Run the virtual rig with ``config`` through ``inputs`` (T, 5) over a virtual
    CAN bus; returns the recorded columns (signal table names, SI, ``time``)."""
    protocol = RigProtocol()
    channel = channel or f"rig-recording-{uuid.uuid4().hex[:8]}"
    plant = make_plant("ep_bench", config)
    names = protocol.sensor_signal_names
    sensor_ids = {protocol.db.get_message_by_name(m).frame_id for m in protocol.sensor_messages}
    rows = np.empty((inputs.shape[0], len(names)))
    applied = np.empty_like(inputs)   # the commands as the rig decodes them (DBC resolution)
    counter = None
    with can.Bus(interface="virtual", channel=channel) as rig_bus, \
            can.Bus(interface="virtual", channel=channel) as host_bus:
        rig = VirtualRig(rig_bus, plant, protocol, period_s=dt, command_timeout_s=0.05)
        heartbeat_every = max(1, round(0.01 / dt))   # the host's heartbeat at 100 Hz, asking the rig to arm
        for k, u in enumerate(inputs):
            if k % heartbeat_every == 0:
                beat = protocol.encode_heartbeat(HOST_ARM, k // heartbeat_every)
                host_bus.send(can.Message(arbitration_id=beat.arbitration_id, data=beat.data, is_extended_id=False))
            frame = protocol.encode_command(dict(zip(INPUTS, u)), k)
            host_bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
            decoded, counter = protocol.decode_command(frame.arbitration_id, frame.data, counter)
            applied[k] = [decoded[n] for n in INPUTS]
            rig.cycle()
            values = {}
            while (message := host_bus.recv(0.0)) is not None:
                if message.arbitration_id in sensor_ids:
                    values.update(protocol.decode_sensors(message.arbitration_id, bytes(message.data))[0])
            rows[k] = [values.get(n, np.nan) for n in names]
        if rig.rejected or rig.safe_entries:
            raise RuntimeError(f"virtual rig rejected {dict(rig.rejected)} / went safe {rig.safe_entries} times")
    # row k: sensors after cycle k, command of cycle k+1
    columns = {"time": np.arange(inputs.shape[0] - 1) * dt}
    for j, name in enumerate(names):
        columns[name] = rows[:-1, j]
    for j, name in enumerate(INPUTS):
        columns[name] = applied[1:, j]
    return columns


def generate(out_dir: str | Path, n_cases: int = 30, duration_s: float = 24.0, seed: int = 1,
             plant_config: str = "bench_ep.yaml", key_path: str | Path | None = None, progress: bool = True,
             cases: list[dict] | None = None) -> Path:
    """Write ``n_cases`` recordings (or the given ``cases``, as :func:`plan_cases` makes
    them) to ``out_dir``/recordings and the answer key to ``key_path`` (default
    ``out_dir``/answer_key.json, outside the recordings folder)."""
    out = Path(out_dir)
    rec_dir = out / "recordings"
    rec_dir.mkdir(parents=True, exist_ok=True)
    base = load_yaml(plant_config)
    cases = plan_cases(n_cases, seed) if cases is None else cases
    for i, case in enumerate(cases):
        inputs = scenarios.identification(duration_s, seed=case["scenario_seed"])
        columns = record_case(rig_config(base, case), inputs)
        write_csv(columns, rec_dir / f"{case['case']}.csv")
        if progress:
            print(f"\rrecording {i + 1}/{len(cases)} ({duration_s:g} s each)", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    key = Path(key_path) if key_path else out / "answer_key.json"
    key.write_text(json.dumps({"plant_config": plant_config, "duration_s": duration_s, "seed": seed,
                               "cases": cases}, indent=1))
    return key


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="rig_recordings", description=__doc__.splitlines()[0])
    parser.add_argument("out_dir")
    parser.add_argument("--cases", type=int, default=30)
    parser.add_argument("--duration", type=float, default=24.0, help="seconds per recording")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--plant-config", default="bench_ep.yaml")
    args = parser.parse_args(argv)
    if args.cases < 1 or not args.duration > 0:
        parser.error(f"--cases must be at least 1 and --duration positive (got {args.cases}, {args.duration})")
    try:
        key = generate(args.out_dir, args.cases, args.duration, args.seed, args.plant_config)
    except (ConfigError, ValueError, OSError) as error:
        return fail("rig_recordings", error)
    print(f"{args.cases} recordings in {Path(args.out_dir) / 'recordings'}; answer key (for the scorer only): {key}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
