"""Load and check a rig recording for the diagnosis, and prepare what the
replay needs: inputs, initial state, measured signals, scales and splits.

Row k of a recording holds the sensor sample k and the command applied from
sample k to k+1 (:mod:`hydraulics_hil.csvio`), so row k+1 of the replay follows
from the command of row k (as :func:`hydraulics_sim.replay.replay`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.plants.ep_bench.bench import Bench
from hydraulics_sim.plants.ep_bench.layout import INPUTS, S
from hydraulics_sim.sensors import SensorModel

SLOW_STATES = ("cylinder_position", "cylinder_pressure_a", "cylinder_pressure_b")
# pressures that can change within milliseconds: the median of their first 10 ms. One
# sample carries the transducer's noise (up to ~1 bar on the reference rig, clipped at
# its -1 bar end): a bench at rest then started the replay on the cavitation floor, and
# with entrained air the pressure build-up took 0.3 s longer than the rig's (the demo's
# first scored window then dominated the fit).
FAST_PRESSURES = ("pump_pressure", "control_pressure")
REQUIRED_SENSORS = ("pump_pressure", "swash_angle")  # without these the EP bench cannot be judged
# commands a rig may not have, the value the replay holds each at when it is not
# recorded, and what that means (said in the notes): a pump-only rig has no directional
# valve and no cylinder; a rig whose valve amplifier has no enable line is always enabled
ASSUMED_COMMANDS = {
    "directional_valve": (0.0, "held centred (0: the cylinder lines blocked), as on a pump-only rig"),
    "enable": (1.0, "taken as on throughout (1: the valve amplifier has no enable line)"),
}
# states set from the first samples of the recording (the rig need not start at rest)
INITIAL_FROM_SIGNALS = ("swash_angle", "control_pressure", "coil_current", "spool_position", "pump_pressure",
                        "drive_speed", "cylinder_position", "cylinder_pressure_a", "cylinder_pressure_b")


class DiagnosisError(Exception):
    """A recording or configuration the diagnosis cannot work with; the message says why and what to do."""


@dataclass
class Prepared:
    """A recording ready for the diagnosis (all arrays on the recording's sample grid)."""

    source: str
    dt: float
    time: np.ndarray              # (T,) [s]
    inputs: np.ndarray            # (T-1, 5): command applied from row k to k+1
    signals: tuple[str, ...]      # sensor signals compared (recorded and simulated)
    columns: np.ndarray           # (len(signals),) their columns in SensorModel order
    measured: np.ndarray          # (T, n_signals) recorded values, SI
    y0: np.ndarray                # initial state of the replay
    unused: tuple[str, ...]       # sensor signals of the model the recording lacks


def load(path: str | Path, partial: bool = False, damaged: list | None = None) -> dict[str, np.ndarray]:
    """Columns of a recording (CSV from bag_to_csv, or a rosbag2 bag directory). ``partial``:
    a damaged bag's intact messages (what is left out goes to ``damaged``, see
    :func:`hydraulics_hil.csvio.bag_to_table`).

    Raises:
        DiagnosisError: the file is missing or cannot be read (names the file).
    """
    from hydraulics_hil.bag import BagError

    path = Path(path)
    if not path.exists():
        raise DiagnosisError(f"{path}: no such recording")
    try:
        if path.is_dir():
            from hydraulics_hil.csvio import bag_to_table
            return bag_to_table(path, partial=partial, damaged=damaged)
        from hydraulics_hil.csvio import read_csv
        return read_csv(path)
    except DiagnosisError:
        raise
    except (BagError, ValueError, KeyError, OSError, IndexError) as error:
        text = str(error)   # (the CSV and bag readers' messages start with the path already)
        where = "" if text.startswith(str(path)) else f"{path}: "
        raise DiagnosisError(f"cannot read the recording {where}{text}") from error


def prepare(columns: dict[str, np.ndarray], bench: Bench, source: str = "<recording>",
            min_duration_s: float = 0.0, time_base: str = "stamps", notes: list[str] | None = None) -> Prepared:
    """Check a recording against what the model needs and build the replay's inputs.

    ``time_base``: ``stamps`` (the recorded times must be regular) or ``index`` (each
    row is one rig cycle at the median period, whatever the stamps say: for a rig
    whose cycles are paced by its own timer while the host stamps jitter, such as
    the virtual rig on a loaded machine; the jitter is reported in ``notes``).

    Raises:
        DiagnosisError: missing command or required sensor signals, NaN commands,
            an irregular or too short time base, no excitation.
    """
    table = load_signal_table()
    if "time" not in columns:
        raise DiagnosisError(f"{source}: no time column")
    missing_cmd = [n for n in INPUTS if n not in columns and n not in ASSUMED_COMMANDS]
    if missing_cmd:
        raise DiagnosisError(f"{source}: the recording lacks the command signals {missing_cmd}; the replay "
                             f"needs them ({', '.join(n for n in INPUTS if n not in ASSUMED_COMMANDS)}; "
                             f"{' and '.join(ASSUMED_COMMANDS)} may be left out)")
    columns = dict(columns)
    for name, (value, meaning) in ASSUMED_COMMANDS.items():
        if name not in columns:
            columns[name] = np.full(np.shape(columns["time"]), value)
            if notes is not None:
                notes.append(f"the recording has no {name} command: {meaning}")
    sensor_model = SensorModel({}, 1e-3)
    present = [n for n in sensor_model.names if n in columns and np.isfinite(columns[n]).mean() > 0.99]
    lacking = [n for n in REQUIRED_SENSORS if n not in present]
    if lacking:
        raise DiagnosisError(f"{source}: the recording lacks the sensor signals {lacking} the model needs "
                             f"(present: {', '.join(present) or 'none'})")
    time = np.asarray(columns["time"], dtype=float)
    if time.size < 10:
        raise DiagnosisError(f"{source}: only {time.size} samples")
    steps = np.diff(time)
    dt = float(np.median(steps))
    if time_base not in ("stamps", "index"):
        raise DiagnosisError(f"time_base must be 'stamps' or 'index', not {time_base!r}")
    if time_base == "index" and dt > 0:
        late = np.abs(steps - dt) > 0.5 * dt
        if notes is not None and late.any():
            notes.append(f"time base by sample index at {dt * 1e3:.3f} ms: {int(late.sum())} of {steps.size} stamp "
                         f"steps were off by more than half a period (largest {steps.max() * 1e3:.1f} ms)")
        time = time[0] + np.arange(time.size) * dt
        steps = np.diff(time)
    if not (dt > 0 and np.allclose(steps, dt, rtol=0.05, atol=1e-5)):
        raise DiagnosisError(f"{source}: the time base is irregular (steps {steps.min() * 1e3:.3f} to "
                             f"{steps.max() * 1e3:.3f} ms); resample the recording to a fixed rate first, or, if each row is "
                             f"one rig cycle, use time_base='index' (--time-base index)")
    duration = time[-1] - time[0]
    if duration < min_duration_s:
        raise DiagnosisError(f"{source}: {duration:.1f} s of recording is too short to tell candidates apart: "
                             f"need at least {min_duration_s:.1f} s (a training and a held-out block of excitation)")
    inputs = np.column_stack([columns[n] for n in INPUTS])[:-1].astype(float)
    if not np.all(np.isfinite(inputs)):
        bad = sorted({INPUTS[j] for j in np.argwhere(~np.isfinite(inputs))[:, 1]})
        raise DiagnosisError(f"{source}: NaN commands in {bad} (a gap in the command topic?)")
    for name in INPUTS:
        signal = table.by_name(name)
        values = columns[name]
        if np.any(values < signal.minimum - 1e-9) or np.any(values > signal.maximum + 1e-9):
            raise DiagnosisError(f"{source}: command {name} leaves [{signal.minimum}, {signal.maximum}] "
                                 f"{signal.unit}: wrong units?")
    if np.std(inputs[:, INPUTS.index("valve_voltage")]) < 1e-3 and np.std(inputs[:, INPUTS.index("load_valve_opening")]) < 1e-4:
        raise DiagnosisError(f"{source}: the valve voltage and the load valve never change: no excitation to "
                             f"diagnose from")
    signals = tuple(present)
    if notes is not None and len(present) < len(sensor_model.names):
        notes.append("sensors not compared (not recorded, or more than 1 % of their samples missing; the states "
                     "read from them start at the bench file's initial values): "
                     + ", ".join(n for n in sensor_model.names if n not in present))
    measured = np.column_stack([np.asarray(columns[n], dtype=float) for n in signals])
    measured = _fill_gaps(measured)
    y0 = bench.initial_state()
    for name in INITIAL_FROM_SIGNALS:
        if name in signals:
            # trapped cylinder chambers and the rod change slowly: average their first 100 ms
            # against sensor noise; the fast pressures: median of 10 ms; the rest: the first sample
            column = measured[:, signals.index(name)]
            n = initial_samples(name, dt)
            if name in SLOW_STATES:
                y0[S[name]] = column[:n].mean()
            elif name in FAST_PRESSURES:
                y0[S[name]] = float(np.median(column[:n]))
            else:
                y0[S[name]] = column[0]
    y0[S["swash_angle"]] = np.clip(y0[S["swash_angle"]], bench.physics["swash_min_angle"],
                                   bench.physics["swash_max_angle"])
    stroke = bench.physics["cylinder_stroke"]
    y0[S["cylinder_position"]] = np.clip(y0[S["cylinder_position"]], 0.0, stroke)
    for stop in (0.0, stroke):   # a rod within 1 mm of an end stop rests on it (sensor noise is ~mm)
        if abs(y0[S["cylinder_position"]] - stop) < 1e-3:
            y0[S["cylinder_position"]] = stop
    y0[S["spool_position"]] = np.clip(y0[S["spool_position"]], -bench.physics["spool_max_stroke"],
                                      bench.physics["spool_max_stroke"])
    return Prepared(source=source, dt=dt, time=time - time[0], inputs=np.ascontiguousarray(inputs),
                    signals=signals, columns=np.array([sensor_model.names.index(n) for n in signals]),
                    measured=measured, y0=y0, unused=tuple(n for n in sensor_model.names if n not in signals))


def initial_samples(name: str, dt: float) -> int:
    """Samples the initial value of state ``name`` is read from (:func:`prepare`)."""
    if name in SLOW_STATES:
        return max(1, int(round(0.1 / dt)))
    if name in FAST_PRESSURES:
        return max(1, int(round(0.01 / dt)))
    return 1


def initial_state_std(prepared: Prepared, noise: np.ndarray) -> np.ndarray:
    """Standard deviation [SI] of each state of ``prepared.y0`` from the sensor noise
    ``noise`` (std of each of ``prepared.signals``): sigma / sqrt(n) for a mean of n
    samples, 1.2533 sigma / sqrt(n) for a median (its asymptotic efficiency for normal
    noise), sigma for one sample; 0 for a state not read from a signal."""
    std = np.zeros(prepared.y0.size)
    for j, name in enumerate(prepared.signals):
        if name not in INITIAL_FROM_SIGNALS:
            continue
        n = initial_samples(name, prepared.dt)
        factor = 1.0 if n == 1 else (1.0 if name in SLOW_STATES else 1.2533) / np.sqrt(n)
        std[S[name]] = factor * noise[j]
    return std


def _fill_gaps(values: np.ndarray) -> np.ndarray:
    """Replace the few (< 1 %) non-finite samples by linear interpolation (they are
    counted out of nothing: the rows stay, so the time base is kept)."""
    out = values.copy()
    for j in range(out.shape[1]):
        bad = ~np.isfinite(out[:, j])
        if bad.any():
            idx = np.arange(out.shape[0])
            out[bad, j] = np.interp(idx[bad], idx[~bad], out[~bad, j])
    return out
