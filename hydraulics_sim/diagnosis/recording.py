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

from hydraulics_hil.signals import CYCLE, load_signal_table
from hydraulics_sim.diagnosis.model import DiagnosisModel


class DiagnosisError(Exception):
    """A recording or configuration the diagnosis cannot work with; the message says why and what to do."""

@dataclass
class Prepared:
    """A recording ready for the diagnosis (all arrays on the recording's sample grid)."""

    source: str
    dt: float
    time: np.ndarray              # (T,) [s]
    inputs: np.ndarray            # (T-1, len(model.inputs)): command applied from row k to k+1
    signals: tuple[str, ...]      # sensor signals compared (recorded and simulated)
    columns: np.ndarray           # (len(signals),) their places in the model's sensor_names
    measured: np.ndarray          # (T, n_signals) recorded values, SI
    y0: np.ndarray                # initial state of the replay
    unused: tuple[str, ...]       # sensor signals of the model the recording lacks
    echoed: tuple[str, ...] = ()  # commands replayed as the plant side echoed them (applied_<command>)


def load(path: str | Path, partial: bool = False, damaged: list | None = None,
         signals: str = "ep_bench/signals.yaml") -> dict[str, np.ndarray]:
    """Columns of a recording (CSV from bag_to_csv, or a rosbag2 bag directory). ``partial``:
    a damaged bag's intact messages (what is left out goes to ``damaged``, see
    :func:`hydraulics_hil.csvio.bag_to_table`); ``signals``: the plant's signal table.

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
            return bag_to_table(path, partial=partial, damaged=damaged, signals=signals)
        from hydraulics_hil.csvio import read_csv
        return read_csv(path, signals)
    except DiagnosisError:
        raise
    except (BagError, ValueError, KeyError, OSError, IndexError) as error:
        text = str(error)   # (the CSV and bag readers' messages start with the path already)
        where = "" if text.startswith(str(path)) else f"{path}: "
        raise DiagnosisError(f"cannot read the recording {where}{text}") from error


def prepare(columns: dict[str, np.ndarray], model: DiagnosisModel, source: str = "<recording>",
            min_duration_s: float = 0.0, time_base: str = "stamps", notes: list[str] | None = None,
            table=None) -> Prepared:
    """Check a recording against what the plant's model needs and build the replay's inputs.

    ``time_base``: ``stamps`` (the recorded times must be regular) or ``index`` (each
    row is one rig cycle at the median period, whatever the stamps say: for a rig
    whose cycles are paced by its own timer while the host stamps jitter, such as
    the virtual rig on a loaded machine; the jitter is reported in ``notes``).
    ``table``: the plant's signal table (default: the project's).

    Raises:
        DiagnosisError: missing command or required sensor signals, NaN commands,
            an irregular or too short time base, no excitation.
    """
    table = table or load_signal_table()
    inputs_names = model.inputs
    assumed = model.assumed_commands
    if "time" not in columns:
        raise DiagnosisError(f"{source}: no time column")
    missing_cmd = [n for n in inputs_names if n not in columns and n not in assumed]
    if missing_cmd:
        raise DiagnosisError(f"{source}: the recording lacks the command signals {missing_cmd}; the replay "
                             f"needs them ({', '.join(n for n in inputs_names if n not in assumed)}"
                             + (f"; {' and '.join(assumed)} may be left out)" if assumed else ")"))
    columns = dict(columns)
    for name, (value, meaning) in assumed.items():
        if name not in columns:
            columns[name] = np.full(np.shape(columns["time"]), value)
            if notes is not None:
                notes.append(f"the recording has no {name} command: {meaning}")
    if CYCLE in columns and np.isfinite(np.asarray(columns[CYCLE], dtype=float)).all():
        columns = on_rig_cycles(columns, table, source, notes)
    names = model.sensor_names
    present = [n for n in names if n in columns and np.isfinite(columns[n]).mean() > 0.99]
    lacking = [n for n in model.required_sensors if n not in present]
    if lacking:
        raise DiagnosisError(f"{source}: the recording lacks the sensor signals {lacking} the model needs "
                             f"(present: {', '.join(present) or 'none'})")
    if not present:
        raise DiagnosisError(f"{source}: the recording has none of the sensor signals the model predicts "
                             f"({', '.join(names)})")
    if getattr(model, "commands_from_echo", False):
        # a command the plant side echoes with every sample is known where the command topic
        # was not yet recorded (a recorder that matched the controller late): row k's command
        # is what sample k + 1 says it applied (its last row, the last echo, held)
        columns = dict(columns)
        for name in inputs_names:
            echo = np.asarray(columns.get(f"applied_{name}", []), dtype=float)
            if name in columns and echo.size == np.size(columns[name]) and np.all(np.isfinite(echo)):
                commanded = np.array(columns[name], dtype=float)
                missing = ~np.isfinite(commanded)
                if missing.any():
                    commanded[missing] = np.append(echo[1:], echo[-1])[missing]
                    columns[name] = commanded
                    if notes is not None:
                        notes.append(f"{name}: {int(missing.sum())} samples without a recorded command, taken "
                                     f"from the plant side's echo of what it applied")
    # samples before the first command (the recorder and the plant up before the
    # controller): what the plant was commanded then is not in the recording
    known = np.all(np.isfinite(np.column_stack([np.asarray(columns[n], dtype=float) for n in inputs_names])), axis=1)
    first = int(np.argmax(known)) if known.any() else 0
    if first > 0:
        if notes is not None:
            notes.append(f"the first {first} samples ({columns['time'][first] - columns['time'][0]:.3f} s) came "
                         "before the first command and are left out")
        columns = {k: (v[first:] if np.ndim(v) and np.shape(v)[0] == known.size else v) for k, v in columns.items()}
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
    period = getattr(model, "sample_period_s", None)
    if period and dt != period and abs(dt / period - 1.0) < 0.005:
        # the plant side steps at a fixed period (a sim node, a rig's crystal): its samples'
        # stamps run at the host's clock rate instead (a sim's phase lock moved them 2e-5
        # apart, and the replay of an integrating plant at the stamps' period drifted 0.2 ms
        # over 13 s); each row is one step
        if notes is not None:
            notes.append(f"on the plant side's fixed {period * 1e3:g} ms step (the stamps' median step "
                         f"{dt * 1e3:.5f} ms)")
        time = time[0] + np.arange(time.size) * period
        dt = period
    duration = time[-1] - time[0]
    if duration < min_duration_s:
        raise DiagnosisError(f"{source}: {duration:.1f} s of recording is too short to tell candidates apart: "
                             f"need at least {min_duration_s:.1f} s (a training and a held-out block of excitation)")
    inputs = np.column_stack([columns[n] for n in inputs_names])[:-1].astype(float)
    if not np.all(np.isfinite(inputs)):
        bad = sorted({inputs_names[j] for j in np.argwhere(~np.isfinite(inputs))[:, 1]})
        raise DiagnosisError(f"{source}: NaN commands in {bad} (a gap in the command topic?)")
    for name in inputs_names:
        signal = table.by_name(name)
        values = columns[name]
        if np.any(values < signal.minimum - 1e-9) or np.any(values > signal.maximum + 1e-9):
            raise DiagnosisError(f"{source}: command {name} leaves [{signal.minimum}, {signal.maximum}] "
                                 f"{signal.unit}: wrong units?")
    # what the plant side applied in each step, where it echoes that with its samples
    # (applied_<command>: the gate's decision and the amplifier's dither, which the
    # commanded values do not show): sample k carries step k's, and inputs[k] drives
    # step k + 1
    echoed = [n for n in inputs_names if f"applied_{n}" in columns
              and np.all(np.isfinite(np.asarray(columns[f"applied_{n}"], dtype=float)))]
    retime_unechoed(inputs, inputs_names, columns, echoed, table, notes)
    for name in echoed:
        inputs[:, inputs_names.index(name)] = np.asarray(columns[f"applied_{name}"], dtype=float)[1:]
    if "enable" in echoed:
        # a plant side that echoes only some commands (the rig's RIG_SENSORS_5: the valve
        # voltage, the enable and the directional valve) applied every command at its safe
        # value while its enable was 0
        idle = inputs[:, inputs_names.index("enable")] < 0.5
        safe = table.safe_command()
        for name in inputs_names:
            if name not in echoed and name in safe and idle.any():
                inputs[idle, inputs_names.index(name)] = safe[name]
    if echoed and notes is not None:
        notes.append(f"replayed with the commands the plant side applied in each step, as it echoed them "
                     f"({', '.join(echoed)}), not the commanded values"
                     + (" (the others at their safe values while it was not enabled)"
                        if "enable" in echoed and len(echoed) < len(inputs_names) else ""))
    if model.excitation and all(np.std(inputs[:, inputs_names.index(n)]) < least for n, least in model.excitation):
        moved = " and ".join(n.replace("_", " ") for n, _ in model.excitation)
        raise DiagnosisError(f"{source}: the {moved} never change: no excitation to diagnose from")
    signals = tuple(present)
    if notes is not None and len(present) < len(names):
        notes.append("sensors not compared (not recorded, or more than 1 % of their samples missing; the states "
                     "read from them start at the bench file's initial values): "
                     + ", ".join(n for n in names if n not in present))
    measured = np.column_stack([np.asarray(columns[n], dtype=float) for n in signals])
    measured = _fill_gaps(measured)
    rest = model.rest_samples(inputs)   # (a plant that says where its rest ends: none of the moving samples)
    y0 = model.initial_state(measured if rest is None else measured[:max(int(rest), 1)], signals, dt)
    return Prepared(source=source, dt=dt, time=time - time[0], inputs=np.ascontiguousarray(inputs),
                    signals=signals, columns=np.array([names.index(n) for n in signals]),
                    measured=measured, y0=y0, unused=tuple(n for n in names if n not in signals),
                    echoed=tuple(echoed))


# a commanded change is matched to its echo within this many rows (0.1 s at 1 kHz), and
# an echoed command times the others only if this share of its changes is matched
ECHO_MATCH_ROWS = 100
ECHO_MATCHED_SHARE = 0.8
# ... and only if it equals what was commanded (0.5 % of its range) on this share of the
# samples: the rig's valve voltage, dithered +-5 V, did on 5 % of a real-time HIL bag
ECHO_AGREES_SHARE = 0.5


def retime_unechoed(inputs: np.ndarray, inputs_names: tuple[str, ...], columns: dict, echoed: list[str],
                    table, notes: list[str] | None = None) -> None:
    """Hold each command the plant side does not echo from when it applied it, not from
    when the recorder received it (in place on ``inputs``, (N - 1, n_inputs)).

    A recorder takes the command topic at its own receive times; the rig applies the
    command frame (every command at once: one CAN frame) some ms later, the round trip
    varying with the host (1-19 ms at 1 kHz on SCHED_FIFO here). An echoed command equal
    to what was commanded (not one the amplifier dithers) shows that lag at each of its
    changes: the sample after its commanded change that echoes the new value.
    The others, recorded only as commanded, get the lag of the last such change (a
    scenario's phase changes every command at once: there the lag is measured). (A
    real-time HIL bag of the EP bench, the rig the project's own model with entrained air,
    diagnosed against that very model: 3.4 % of range left in cylinder pressure A at
    50-200 Hz, the load-valve and speed steps replayed 1-19 ms early; re-timed: 0.11 %,
    within the noise.)"""
    unechoed = [n for n in inputs_names if n not in echoed and n in columns and n != "enable"]
    if not unechoed:
        return
    rows, lags, reference = [], [], []
    for name in echoed:
        if name == "enable":
            continue
        commanded = np.asarray(columns[name], dtype=float)
        echo = np.asarray(columns[f"applied_{name}"], dtype=float)
        signal = table.by_name(name)
        tolerance = 0.005 * (signal.maximum - signal.minimum)
        if np.mean(np.abs(echo[1:] - commanded[:-1]) <= tolerance) < ECHO_AGREES_SHARE:
            continue   # an echo the plant side changes (an amplifier's dither): no clock for the others
        changes = np.flatnonzero(np.abs(np.diff(commanded)) > tolerance) + 1
        found_rows, found_lags = [], []
        for r in changes:
            # the sample of the window closest to the new value (the first of equals: a step's
            # echo stays at it; a ramp's passes it once)
            error = np.abs(echo[r:r + ECHO_MATCH_ROWS] - commanded[r])
            hit = int(np.argmin(error))
            if error[hit] <= tolerance:
                # (row r's command drives step r + 1, whose sample r + 1 echoes it: hit 1 is
                # no delay beyond the recorder's)
                found_rows.append(r)
                found_lags.append(max(hit - 1, 0))
        if changes.size and len(found_rows) >= ECHO_MATCHED_SHARE * changes.size:
            rows += found_rows
            lags += found_lags
            reference.append(name)
    if not rows:
        return
    order = np.argsort(rows)
    rows_a, lags_a = np.asarray(rows)[order], np.asarray(lags)[order]
    n = inputs.shape[0]
    # each row's lag: that of the last timed change at or before it (the first's before that)
    lag = lags_a[np.maximum(np.searchsorted(rows_a, np.arange(n), side="right") - 1, 0)]
    source_row = np.maximum(np.arange(n) - lag, 0)
    for name in unechoed:
        commanded = np.asarray(columns[name], dtype=float)[:-1]
        inputs[:, inputs_names.index(name)] = commanded[source_row]
    if notes is not None:
        notes.append(f"{', '.join(unechoed)} (not echoed) held from when the plant side applied them, as its echo "
                     f"of {', '.join(reference)} (the same command frame) shows: {int(lags_a.min())}-"
                     f"{int(lags_a.max())} samples (median {float(np.median(lags_a)):g}) after the recorder took them, "
                     f"at {lags_a.size} changes")


def on_rig_cycles(columns: dict, table, source: str = "<recording>", notes: list[str] | None = None,
                  most_missing: float = 0.01) -> dict:
    """A recording put on the rig's own clock, its cycle count (``rig_cycle``, which the
    bridge unwraps from the sensor frames' counter): row k is cycle k, at the period of
    consecutive cycles' stamps. Cycles the recording lacks (a recorder held off the CPU)
    get rows with the sensors missing (interpolated later, see :func:`_fill_gaps`) and the
    commands and echoes of the row before (held). Stalls of the host's stamps do not move
    a sample.

    Raises:
        DiagnosisError: the count does not rise (a restart inside the recording), or more
            than ``most_missing`` of the cycles are not in it.
    """
    cycles = np.asarray(columns[CYCLE], dtype=float)
    t = np.asarray(columns["time"], dtype=float)
    steps = np.diff(cycles)
    if cycles.size < 2 or np.any(steps <= 0) or np.any(steps != np.round(steps)):
        bad = int(np.argmax(steps <= 0)) if cycles.size >= 2 else 0
        raise DiagnosisError(f"{source}: the rig's cycle count ({CYCLE}) does not rise by whole cycles (at sample "
                             f"{bad + 1}: a restart of the rig or the bridge inside the recording?)")
    # the period: the mean of consecutive cycles' stamp steps, leaving out those over 5 median
    # steps (a stall the rig resynchronised after). Not the median: the steps of a rig paced
    # on absolute deadlines scatter skewed (5-95 %: 0.60-1.37 ms), their median was 1.004 ms
    # where the mean was 1.0000 ms
    step_s = np.diff(t)[steps == 1] if np.any(steps == 1) else np.diff(t)
    dt = float(np.mean(step_s[step_s < 5.0 * np.median(step_s)]))
    index = (cycles - cycles[0]).astype(np.int64)
    n = int(index[-1]) + 1
    missing = n - cycles.size
    holes = steps[steps > 1] - 1
    if missing > most_missing * n:
        raise DiagnosisError(f"{source}: {missing} of the rig's {n} cycles are not in the recording "
                             f"({100 * missing / n:.1f} %, {holes.size} holes, the longest {int(holes.max())} cycles): "
                             f"the recorder did not keep up, and a replay cannot bridge that much (at most "
                             f"{100 * most_missing:g} %)")
    held = set(table.names("command")) | set(table.echoes())
    inserted = np.setdiff1d(np.arange(n), index)
    before = index[np.searchsorted(index, inserted) - 1]   # each inserted row's last recorded row
    out = {}
    for name, values in columns.items():
        if name == "time" or not (np.ndim(values) and np.shape(values)[0] == cycles.size):
            out[name] = values
            continue
        full = np.full(n, np.nan)
        full[index] = np.asarray(values, dtype=float)
        if name in held:
            full[inserted] = full[before]
        out[name] = full
    out["time"] = t[0] + np.arange(n) * dt
    if notes is not None:
        notes.append(f"on the rig's cycle count ({CYCLE}) at {dt * 1e3:.3f} ms per cycle, not the host's stamps"
                     + (f"; {missing} of its {n} cycles are not in the recording ({holes.size} holes, the longest "
                        f"{int(holes.max())}): the sensors interpolated, the commands held across them" if missing
                        else ""))
    return out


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
