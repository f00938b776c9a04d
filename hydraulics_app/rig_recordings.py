"""Recordings from the virtual rig with hidden effects, for the blinded
benchmark of the gap diagnosis.

Each case runs the :class:`~hydraulics_can.virtual_rig.VirtualRig` (the plant the bench
file is for, with the case's effects switched on, sensor noise on every case) behind the
plant's DBC (``config/<plant>/rig.dbc``) on a python-can ``virtual`` bus, with a host that
sends the plant's open-loop identification scenario (its ``SCENARIO``; the EP bench's is
:func:`hydraulics_sim.plants.ep_bench.scenarios.identification`) as command frames
(counter and CRC) and decodes the sensor frames, so every recorded value went through the
protocol's scaling. It writes one CSV per case (the format ``bag_to_csv`` writes) and
the answer key to a *separate* file that only the scorer reads.

    ./hil run rig_recordings OUT_DIR --cases 30 --duration 24 --seed 1
    ./hil run rig_recordings OUT_DIR --cases 12 --plant-config fixed_pump_line/bench.yaml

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
from hydraulics_ctrl.open_loop import plant_scenario
from hydraulics_hil.csvio import fail, write_csv
from hydraulics_hil.paths import ConfigError, load_yaml
from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants import make_plant, plant_files, plant_of
from hydraulics_sim.plants.ep_bench import scenarios

# effect types hidden in the EP bench's cases: every model effect of its registry (sensor
# effects are the alignment's and the noise floor's business, not candidates); another
# plant's are the effects of its gap diagnosis (:func:`hidden_types`)
HIDDEN_TYPES = ("spool_friction", "swash_friction", "valve_deadband", "volumetric_loss", "torque_loss",
                "flow_forces", "feedback_offset", "entrained_air", "cylinder_friction", "cylinder_leakage",
                "drive_speed_ripple")
MAGNITUDE = (0.5, 2.0)          # x the bench file's magnitude, log-uniform
NOISE_STD = (0.0005, 0.002)     # relative sensor noise (x signal range of the table), uniform

# --- the variant rig: a rig that is not the diagnosis's model ---------------------------------
# What a real rig does that the candidates' forms do not (issue 25 item 6): its own nominal
# values inside the bench file's tolerances, effect shapes other than the bench file's (a
# Tustin-like Stribeck exponent instead of the Gaussian, another static/Coulomb ratio and
# Stribeck velocity, a turbulent share of the leakage, another polytropic index, ...), a
# friction law the registry does not have (the cylinder seal's LuGre dynamic friction: presliding
# and frictional lag, where every candidate is a static map), a latency of its own on every
# sensor channel, coloured (low-pass) noise and a slow drift.
VARIANT_TYPES = HIDDEN_TYPES + ("sensor_delay",)   # sensor_delay: one channel lags 3-8 ms
VARIANT_DELAY_CHANNELS = ("pump_pressure", "control_pressure", "swash_angle", "drive_torque")
# another plant's channels a hidden sensor_delay may hit (its variant rig's)
PLANT_DELAY_CHANNELS = {"espcs": ("cylinder_pressure_1", "pump_pressure_a", "motor_speed", "cylinder_position"),
                        "fixed_pump_line": ("pump_pressure", "drive_speed"),
                        "excavator": ("pump_pressure", "ls_pressure", "boom_pressure_a", "swash_angle")}
CHANNEL_LATENCY_S = (0.0, 1.0e-3)     # every channel's own latency (anti-alias filter, frame slot)
HIDDEN_DELAY_S = (3.0e-3, 8.0e-3)
# transducer noise through its anti-alias filter (a first-order low pass at 50-500 Hz), of
# the own rig's white noise level; a slow drift (warm-up) of 0.02-0.1 % of full scale
COLOURED_STD = (0.0005, 0.0015)       # x the table's range
COLOURED_CORRELATION_S = (0.0003, 0.003)
DRIFT = (0.0002, 0.001)               # x the table's range, over the recording
TOLERANCE_INSIDE = 0.9                # nominal values drawn over this share of each band (log)
LEAK_REFERENCE_PA = 2.0e7             # the turbulent share of the leakage is set at 200 bar
# the cylinder seal's LuGre friction (Canudas de Wit et al. 1995): the bristles' deflection at
# the Coulomb force F_c / sigma_0 (presliding distance; tens of um for elastomer seals), and
# their micro-damping sigma_1 as a damping ratio against the load mass, sigma_1 / (2 sqrt(sigma_0 m))
BRISTLE_DEFLECTION_M = (2.0e-5, 1.0e-4)
BRISTLE_DAMPING_RATIO = (0.1, 0.7)


def hidden_types(base: dict) -> tuple[str, ...]:
    """The effect types a plant's cases hide: the EP bench's :data:`HIDDEN_TYPES`, another
    plant's the effects its gap diagnosis ranks (its ``DiagnosisModel.effects``)."""
    if plant_of(base) == "ep_bench":
        return HIDDEN_TYPES
    from hydraulics_sim.diagnosis.model import model_for
    return tuple(model_for(base, "bench file").effects)


def plan_cases(n_cases: int, seed: int, types: tuple[str, ...] = HIDDEN_TYPES) -> list[dict]:
    """Case list: about 1/8 without hidden effect, 1/5 with two, the rest one effect,
    every type used; magnitudes and noise random."""
    rng = np.random.default_rng(seed)
    n_none = max(1, round(n_cases / 8)) if n_cases >= 3 else 0
    n_two = max(1, round(n_cases / 5)) if n_cases >= 3 else 0
    n_one = n_cases - n_none - n_two
    effects: list[list[str]] = [[]] * n_none
    effects += [[types[i % len(types)]] for i in range(n_one)]
    for _ in range(n_two):
        effects.append(sorted(rng.choice(types, 2, replace=False).tolist()))
    order = rng.permutation(len(effects))
    cases = []
    for k, i in enumerate(order):
        hidden = effects[i]
        cases.append({"case": f"case_{k:02d}_{int(rng.integers(0, 16 ** 6)):06x}",
                      "effects": {name: float(np.exp(rng.uniform(*np.log(MAGNITUDE)))) for name in hidden},
                      "noise_relative_std": float(rng.uniform(*NOISE_STD)),
                      "scenario_seed": int(rng.integers(0, 2**31)), "noise_seed": int(rng.integers(0, 2**31))})
    return cases


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def variant_types(base: dict) -> tuple[str, ...]:
    """The effect types a plant's variant cases hide: its own and a channel's delay."""
    return VARIANT_TYPES if plant_of(base) == "ep_bench" else hidden_types(base) + ("sensor_delay",)


def _variant_effect(name: str, scale: float, values: dict, rng: np.random.Generator, speed: float,
                    plant: str = "ep_bench", law: np.random.Generator | None = None, load_mass: float = 0.0) -> dict:
    """The hidden effect ``name`` as the variant rig has it: ``scale`` x the bench file's
    size, in a shape of its own (the parameters, shape keys included, for the rig's file).
    ``law``: the draws of a cylinder friction's LuGre bristles (their own stream, so that
    the other cases' draws stay as they were; None: the static map)."""
    v = {k: float(x) for k, x in values.items()}
    out = {k: scale * x for k, x in v.items()}
    if plant != "ep_bench":
        if name == "speed_fluctuation":   # the servo pump's (seed 001 4.2.1): its own load/speed split
            out["speed_fluctuation_load"] *= _log_uniform(rng, 0.5, 2.0)
            out["speed_fluctuation_speed"] *= _log_uniform(rng, 0.5, 2.0)
        return {k: float(x) for k, x in out.items()}
    if name == "spool_friction":       # seed 002 (12b) with another curve
        out["spool_static_friction"] = out["spool_coulomb_friction"] * rng.uniform(1.1, 2.5)
        out["spool_stribeck_coefficient"] = v["spool_stribeck_coefficient"] * _log_uniform(rng, 0.3, 3.0)
        out["spool_stribeck_exponent"] = rng.uniform(0.6, 1.2)
    elif name == "cylinder_friction":
        out["cylinder_static_friction"] = out["cylinder_coulomb_friction"] * rng.uniform(1.1, 2.5)
        out["cylinder_stribeck_velocity"] = _log_uniform(rng, 3e-3, 3e-2)
        out["cylinder_stribeck_exponent"] = rng.uniform(0.6, 1.2)
        if law is not None:   # a seal's dynamic friction (LuGre), where the registry has a static map
            stiffness = out["cylinder_coulomb_friction"] / _log_uniform(law, *BRISTLE_DEFLECTION_M)
            out["cylinder_bristle_stiffness"] = stiffness
            out["cylinder_bristle_damping"] = law.uniform(*BRISTLE_DAMPING_RATIO) * 2.0 * np.sqrt(stiffness * load_mass)
    elif name == "volumetric_loss":     # part of the loss through a turbulent gap (sqrt law)
        laminar = rng.uniform(0.3, 0.8)
        at_reference = out["leak_p"] * LEAK_REFERENCE_PA + out["leak_pw"] * LEAK_REFERENCE_PA * speed
        out.update(leak_p=laminar * out["leak_p"], leak_pw=laminar * out["leak_pw"],
                   leak_turbulent=(1 - laminar) * at_reference / np.sqrt(LEAK_REFERENCE_PA))
    elif name == "torque_loss":         # each term of the polynomial of its own size
        out = {k: x * _log_uniform(rng, 0.6, 1.6) for k, x in out.items()}
    elif name == "valve_deadband":
        out["valve_overlap"] *= _log_uniform(rng, 0.7, 1.4)
        out["valve_leak_area"] *= _log_uniform(rng, 0.5, 2.0)
    elif name == "entrained_air":
        out["air_polytropic_index"] = rng.uniform(1.0, 1.4)
    elif name == "cylinder_leakage":
        out["cylinder_external_leakage"] = out["cylinder_internal_leakage"] * rng.uniform(0.0, 0.5)
    return {k: float(x) for k, x in out.items()}


def plan_variant(cases: list[dict], base: dict, seed: int) -> list[dict]:
    """Give each case what makes the variant rig differ from the model (module comment):
    nominal values, effect shapes, channel latencies, coloured noise and drift. A hidden
    ``sensor_delay`` becomes ``sensor_delay:<channel>`` with its delay in ``delays_s``.
    Any plant with a gap diagnosis: its tolerances, its sensors; the shapes are the EP
    bench's and the servo pump's speed fluctuation (the servo pump's maps are tables the
    variant scales only)."""
    from hydraulics_sim.diagnosis.candidates import tolerances
    from hydraulics_sim.diagnosis.model import model_for
    plant = plant_of(base)
    model = model_for(base, "bench file")
    bands = tolerances(base, model, "bench file")
    if plant == "ep_bench":
        from hydraulics_sim.plants.ep_bench.bench import sensor_model
        sensors, delay_channels, speed = sensor_model({}, 1e-3).names, VARIANT_DELAY_CHANNELS, scenarios.NOMINAL_SPEED
    else:
        sensors, delay_channels, speed = model.sensor_names, PLANT_DELAY_CHANNELS[plant], 0.0
    rng = np.random.default_rng([seed, 25])
    out = []
    for case in cases:
        case = dict(case)
        effects = dict(case["effects"])
        delays = {ch: float(rng.uniform(*CHANNEL_LATENCY_S)) for ch in sensors}
        if "sensor_delay" in effects:
            del effects["sensor_delay"]
            channel = str(rng.choice(delay_channels))
            delays[channel] = float(rng.uniform(*HIDDEN_DELAY_S))
            effects[f"sensor_delay:{channel}"] = 1.0
        case["effects"] = effects
        nominal = {}
        for name, (lo, hi) in sorted(bands.items()):
            lo, hi = np.log(lo), np.log(hi)
            margin = 0.5 * (1 - TOLERANCE_INSIDE) * (hi - lo)
            nominal[name] = float(np.exp(rng.uniform(lo + margin, hi - margin)))
        case["variant"] = {
            "nominal": nominal,
            "effect_parameters": {name: _variant_effect(name, scale, base["effects"][name], rng, speed, plant,
                                                        law=np.random.default_rng([case["scenario_seed"], 26]),
                                                        load_mass=float(base["parameters"].get("load_mass", 0.0)))
                                  for name, scale in effects.items() if not name.startswith("sensor_delay")},
            "delays_s": delays,
            "white_relative_std": case["noise_relative_std"],
            "coloured_relative_std": float(rng.uniform(*COLOURED_STD)),
            "coloured_correlation_s": float(rng.uniform(*COLOURED_CORRELATION_S)),
            "drift_relative": float(rng.uniform(*DRIFT)), "sensor_seed": int(rng.integers(0, 2**31))}
        out.append(case)
    return out


def variant_sensors(columns: dict[str, np.ndarray], variant: dict, protocol: RigProtocol,
                    ranges: dict[str, float]) -> dict[str, np.ndarray]:
    """What the variant rig's transducers add to the decoded (noise-free) sensor columns:
    each channel's delay (linear interpolation, the first value held before it), white
    noise (``white_relative_std``, the ADC's), first-order low-pass noise (the sensor's,
    through its filter), a slow drift (a quarter sine over the recording, from 0), then
    the DBC's resolution again."""
    from scipy.signal import lfilter
    t = columns["time"]
    dt = float(t[1] - t[0])
    rng = np.random.default_rng(variant["sensor_seed"])
    resolution = protocol.resolution()
    a = np.exp(-dt / variant["coloured_correlation_s"])
    out = dict(columns)
    echoes = protocol.table.echoes()   # (the echo of the applied command: digital, no transducer)
    for name in protocol.sensor_signal_names:
        if name in echoes:
            continue
        x = np.interp(t - variant["delays_s"].get(name, 0.0), t, columns[name])
        span = ranges[name]
        noise = lfilter([np.sqrt(1 - a * a)], [1.0, -a], rng.standard_normal(t.size))
        x = x + variant["coloured_relative_std"] * span * noise
        x = x + variant.get("white_relative_std", 0.0) * span * rng.standard_normal(t.size)
        x = x + variant["drift_relative"] * span * rng.choice((-1.0, 1.0)) * np.sin(0.5 * np.pi * t / t[-1])
        lsb = resolution[name][0]
        out[name] = np.round(x / lsb) * lsb
    return out


def rig_config(base: dict, case: dict) -> dict:
    """The virtual rig's bench file for a case: the hidden effects at their scaled
    magnitudes plus sensor noise (where the plant models it: the EP bench's
    ``sensor_noise``; else :func:`add_noise` adds it to the recording); everything else
    as the nominal file. A variant case (:func:`plan_variant`) brings its own nominal
    values and effect parameters."""
    config = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    config["effects"] = {k: dict(v) for k, v in (base.get("effects") or {}).items()}
    variant = case.get("variant")
    if variant:
        # (the EP bench file holds its nominal values under parameters, the others at the top)
        (config["parameters"] if plant_of(base) == "ep_bench" else config).update(variant["nominal"])
        config["effects"].update({k: dict(v) for k, v in variant["effect_parameters"].items()})
        # (no white noise on the plant's side: variant_sensors adds it after each channel's
        # latency, as an ADC does after its anti-alias filter)
        config["enabled_effects"] = sorted(variant["effect_parameters"])
        return config
    for name, scale in case["effects"].items():
        # (a plant whose file has no effects section of its own, the drive train's units
        # theirs: the sizes the diagnosis takes as scale 1)
        reference = config["effects"].get(name) or _configured(base, name)
        config["effects"][name] = {k: scale * float(v) for k, v in reference.items()}
    if plant_of(base) != "ep_bench":
        config["enabled_effects"] = sorted(case["effects"])
        return config
    config["effects"]["sensor_noise"] = {"relative_std": case["noise_relative_std"]}
    config["enabled_effects"] = sorted(case["effects"]) + ["sensor_noise"]
    config["sensor_seed"] = case["noise_seed"]
    return config


def _configured(base: dict, name: str) -> dict[str, float]:
    """Effect ``name``'s configured size as the plant's gap diagnosis reads it (scale 1)."""
    from hydraulics_sim.diagnosis.model import model_for
    return dict(model_for(base, "bench file").effect_settings[name])


def add_noise(columns: dict[str, np.ndarray], relative_std: float, seed: int,
              protocol: RigProtocol) -> dict[str, np.ndarray]:
    """White sensor noise of ``relative_std`` x each sensor's range in the signal table
    (seeded), then the DBC's resolution again: the sensor noise of a plant whose model
    has no sensor chain (what the EP bench's ``sensor_noise`` does inside the plant)."""
    rng = np.random.default_rng(seed)
    resolution = protocol.resolution()
    out = dict(columns)
    echoes = protocol.table.echoes()
    for name in protocol.sensor_signal_names:
        if name in echoes:
            continue
        signal = protocol.table.by_name(name)
        x = columns[name] + relative_std * (signal.maximum - signal.minimum) * rng.standard_normal(columns[name].size)
        lsb = resolution[name][0]
        out[name] = np.clip(np.round(x / lsb) * lsb, signal.minimum, signal.maximum)
    return out


def record_case(config: dict, inputs: np.ndarray, dt: float = 1e-3, channel: str | None = None) -> dict[str, np.ndarray]:
    """Run the virtual rig with ``config`` through ``inputs`` (T, the plant's commands) over
    a virtual CAN bus; returns the recorded columns (signal table names, SI, ``time``)."""
    plant_name = plant_of(config)
    files = plant_files(plant_name)
    protocol = RigProtocol(files.dbc, load_signal_table(files.signals))
    channel = channel or f"rig-recording-{uuid.uuid4().hex[:8]}"
    plant = make_plant(plant_name, config)
    commands = tuple(plant.command_names)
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
            frame = protocol.encode_command(dict(zip(commands, u)), k)
            host_bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
            decoded, counter = protocol.decode_command(frame.arbitration_id, frame.data, counter)
            applied[k] = [decoded[n] for n in commands]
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
    for j, name in enumerate(commands):
        columns[name] = applied[1:, j]
    return columns


def generate(out_dir: str | Path, n_cases: int = 30, duration_s: float = 24.0, seed: int = 1,
             plant_config: str = "ep_bench/bench.yaml", key_path: str | Path | None = None, progress: bool = True,
             cases: list[dict] | None = None, variant: bool = False) -> Path:
    """Write ``n_cases`` recordings (or the given ``cases``, as :func:`plan_cases` makes
    them) to ``out_dir``/recordings and the answer key to ``key_path`` (default
    ``out_dir``/answer_key.json, outside the recordings folder). ``variant``: from the
    variant rig (:func:`plan_variant`; the EP bench's and the servo pump's), not the model's own.

    Raises:
        ValueError: a variant rig asked of a plant that has none.
    """
    base = load_yaml(plant_config)
    plant = plant_of(base)
    if variant and plant != "ep_bench" and plant not in PLANT_DELAY_CHANNELS:
        raise ValueError(f"the {plant} plant has no variant rig, its own rig only")
    out = Path(out_dir)
    rec_dir = out / "recordings"
    rec_dir.mkdir(parents=True, exist_ok=True)
    if cases is None:
        cases = plan_cases(n_cases, seed, variant_types(base) if variant else hidden_types(base))
    scenario, _names = plant_scenario(plant)
    files = plant_files(plant)
    protocol = RigProtocol(files.dbc, load_signal_table(files.signals))
    if variant:
        cases = plan_variant(cases, base, seed)
        if plant == "ep_bench":
            from hydraulics_sim.plants.ep_bench.bench import sensor_model
            table = sensor_model({}, 1e-3)
            ranges = dict(zip(table.names, table.ranges[:, 1] - table.ranges[:, 0]))
        else:
            ranges = {s.name: s.maximum - s.minimum for s in protocol.table.of("sensor")}
    for i, case in enumerate(cases):
        inputs = scenario(duration_s, 1e-3, case["scenario_seed"])
        columns = record_case(rig_config(base, case), inputs)
        if variant:
            columns = variant_sensors(columns, case["variant"], protocol, ranges)
        elif plant != "ep_bench":
            columns = add_noise(columns, case["noise_relative_std"], case["noise_seed"], protocol)
        write_csv(columns, rec_dir / f"{case['case']}.csv", files.signals)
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
    parser.add_argument("--plant-config", default="ep_bench/bench.yaml",
                        help="bench file of the rig's plant (its plant key; e.g. fixed_pump_line/bench.yaml)")
    parser.add_argument("--variant", action="store_true",
                        help="record from the variant rig (other nominal values, effect shapes, latencies, noise)")
    args = parser.parse_args(argv)
    if args.cases < 1 or not args.duration > 0:
        parser.error(f"--cases must be at least 1 and --duration positive (got {args.cases}, {args.duration})")
    try:
        key = generate(args.out_dir, args.cases, args.duration, args.seed, args.plant_config, variant=args.variant)
    except (ConfigError, ValueError, OSError) as error:
        return fail("rig_recordings", error)
    print(f"{args.cases} recordings in {Path(args.out_dir) / 'recordings'}; answer key (for the scorer only): {key}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
