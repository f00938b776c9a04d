"""Bag <-> CSV: one row per sensor sample, one column per signal of the signal
table (SI unit in the header), time in seconds. The command columns of row k
hold the command applied over the step from sample k to sample k+1: in a
lockstep recording the command stamped with sample k's time, otherwise the
last command received before sample k+1. These are the formats the replay and
the gap diagnosis read.

    ./hil run bag_to_csv BAG OUT.csv
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
from pathlib import Path

import numpy as np

from hydraulics_hil.bag import BagError, read_raw
from hydraulics_hil.signals import CYCLE, load_signal_table


def header(name: str, unit: str) -> str:
    return f"{name} [{unit}]"


DAMAGE_SHOWN = 5   # damaged messages named one by one in a message


def damage_check(table, names, values) -> str | None:
    """Why a decoded signal message cannot be a recording's message (bytes damaged in
    the bag), or None: an unknown signal name, a value that is not finite or outside the
    signal table's range (beyond its transducer's). (A stamp is not judged: a lockstep
    recording's are sim time, far from when the recorder took them.)"""
    for name, value in zip(names, values):
        try:
            signal = table.by_name(name)
        except KeyError:
            return f"unknown signal name {name!r}"
        if not signal.in_range(float(value)):
            return f"{name} = {float(value)!r} {signal.unit} is outside [{signal.minimum}, {signal.maximum}]"
    return None


def bag_to_table(path: str | Path, partial: bool = False, damaged: list | None = None,
                 signals: str = "ep_bench/signals.yaml") -> dict[str, np.ndarray]:
    """Columns by signal name (plus ``time``) from a bag's sensor and command topics.
    Time [s] = the sensor samples' stamps; commands are held from their receive time.
    Needs no ROS install: the CDR bytes are decoded by rosbags' Jazzy type store.

    Every message is checked (:func:`damage_check`, and whether it decodes at all): a
    damaged one is never a silent value. Without ``partial`` the first is a BagError
    naming where it is; with it, damaged messages are left out and ``(record time [s],
    topic, reason)`` of each goes to ``damaged``, as the unreadable parts do (reason
    starting "part").

    Raises:
        BagError: an unreadable part or a damaged message (without ``partial``).
    """
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    table = load_signal_table(signals)
    sensors, commands = [], []
    skipped: list = []
    damaged = damaged if damaged is not None else []
    for topic, _type, t_ns, raw in read_raw(path, [table.topics["sensors"], table.topics["command"]],
                                            partial=partial, skipped=skipped):
        try:
            msg = typestore.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
            reason = damage_check(table, msg.name, msg.position)
        except Exception as error:  # noqa: BLE001 - whatever damaged bytes make the decoder raise
            reason = f"does not decode ({type(error).__name__}: {error})"
        if reason is not None:
            if not partial:
                raise BagError(f"{path}: a damaged message on {topic} recorded at {t_ns * 1e-9:.6f} s: {reason} "
                               f"(bag_to_csv / diagnose --partial leave damaged messages out and say where)")
            damaged.append((t_ns * 1e-9, topic, reason))
            continue
        values = dict(zip(msg.name, msg.position))
        if topic == table.topics["sensors"]:
            sensors.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, t_ns, values))
        else:
            commands.append((t_ns, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, values))
    damaged += [(math.nan, file, why if position is None else f"part unreadable after message {position}: {why}")
                for file, position, why in skipped]
    if not sensors:
        raise ValueError(f"{path}: no sensor messages on {table.topics['sensors']}")
    sensors.sort(key=lambda s: s[0])
    # a lockstep sim repeats its sample while it waits for the command: keep each sample once
    sensors = [s for i, s in enumerate(sensors) if i == 0 or s[0] != sensors[i - 1][0]]
    columns: dict[str, list[float]] = {"time": [s[0] for s in sensors]}
    optional = {*table.echoes(), CYCLE}   # what only some plant sides send: no column where none did
    for signal in table.of("sensor"):
        if signal.name in optional and not any(signal.name in s[2] for s in sensors):
            continue
        columns[signal.name] = [s[2].get(signal.name, np.nan) for s in sensors]
    commands.sort(key=lambda c: c[0])
    received = np.array([c[0] for c in commands], dtype=np.int64)
    by_stamp = {c[1]: c[2] for c in commands}
    applied = []
    for k, (stamp, _t_ns, _values) in enumerate(sensors):
        answer = by_stamp.get(round(stamp * 1e9))  # lockstep: the answer to this very sample
        if answer is None and k + 1 < len(sensors):
            i = np.searchsorted(received, sensors[k + 1][1], side="right") - 1
            answer = commands[i][2] if i >= 0 else None
        applied.append(answer or {})
    for signal in table.of("command"):
        columns[signal.name] = [a.get(signal.name, np.nan) for a in applied]
    return {k: np.asarray(v, dtype=float) for k, v in columns.items()}


def write_csv(columns: dict[str, np.ndarray], out: str | Path, signals: str = "ep_bench/signals.yaml") -> None:
    table = load_signal_table(signals)
    names = [n for n in columns if n != "time"]
    # the header first: a column the table lacks raises before ``out`` is opened (an
    # existing file is not truncated to nothing)
    head = ["time [s]"] + [header(n, table.by_name(n).unit) for n in names]
    with open(out, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(head)
        for i in range(columns["time"].size):
            writer.writerow([repr(float(columns["time"][i]))] + [repr(float(columns[n][i])) for n in names])


class CsvError(ValueError):
    """A CSV that is not a recording of the signal table; the message names the file,
    the row or column, and what is wrong with it."""


def read_csv(path: str | Path, signals: str = "ep_bench/signals.yaml") -> dict[str, np.ndarray]:
    """Columns by signal name from a CSV written by :func:`write_csv` (units checked).

    An empty cell or ``nan`` reads as NaN (a missing sample); every other cell must be a
    number, and every row as long as the header.

    Raises:
        CsvError: not UTF-8 text, no header or no rows, a column that is not a known
            signal, has the wrong unit or is repeated, no time column, a short row, or a
            cell that is not a number (named by its line and column).
        OSError: the file cannot be opened.
    """
    table = load_signal_table(signals)
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = [row for row in csv.reader(handle) if row]
    except UnicodeDecodeError as error:
        raise CsvError(f"{path}: not a CSV text file ({error.reason} at byte {error.start})") from None
    except csv.Error as error:
        raise CsvError(f"{path}: not a readable CSV ({error})") from None
    if len(rows) < 2:
        raise CsvError(f"{path}: {'empty' if not rows else 'a header and no rows'}; expected a header "
                       f"'time [s]', '<signal> [<unit>]', ... and one row per sample (bag_to_csv writes it)")
    names = []
    for column in rows[0]:
        name, _, unit = column.strip().partition(" [")
        unit = unit.rstrip("]")
        if name != "time" and name not in table.names():
            raise CsvError(f"{path}: column {column!r} is not a signal of the signal table "
                           f"({signals}; known: time, {', '.join(table.names())})")
        expected = "s" if name == "time" else table.by_name(name).unit
        if unit != expected:
            raise CsvError(f"{path}: column {name!r} is in {unit!r}, expected {expected!r} (SI)")
        if name in names:
            raise CsvError(f"{path}: column {name!r} appears twice")
        names.append(name)
    if "time" not in names:
        raise CsvError(f"{path}: no 'time [s]' column")
    for r, row in enumerate(rows[1:]):
        if len(row) != len(names):
            raise CsvError(f"{path}: line {r + 2} has {len(row)} cells, the header {len(names)}")
    try:
        data = np.array(rows[1:], dtype=float)   # (numpy converts in C; the loop below only on a failure)
    except ValueError:
        data = np.empty((len(rows) - 1, len(names)))
        for r, row in enumerate(rows[1:]):
            for c, cell in enumerate(row):
                try:
                    data[r, c] = float(cell) if cell.strip() else np.nan
                except ValueError:
                    raise CsvError(f"{path}: line {r + 2}, column {names[c]!r}: {cell[:40]!r} "
                                   f"is not a number") from None
    if not np.all(np.isfinite(data[:, names.index("time")])):
        raise CsvError(f"{path}: the time column has empty or non-finite cells")
    return {name: data[:, i] for i, name in enumerate(names)}


def fail(prog: str, error: object) -> int:
    """A command's one-line error on stderr and its exit status 2 (no traceback: the
    message says what is wrong with which file)."""
    print(f"{prog}: {error}", file=sys.stderr)
    return 2


def unwritable(path: str | Path, directory: bool = False) -> str | None:
    """Why output ``path`` could not be written, or None; nothing is created. Checked
    before a long run, so that its result is not lost at the end. A file needs an existing
    writable directory; a ``directory`` (created with its parents) needs its nearest
    existing ancestor to be one."""
    where = Path(path).resolve()
    if directory:
        while not where.exists():
            where = where.parent
    else:
        where = where.parent
    if not where.exists():
        return f"{where} does not exist"
    if not where.is_dir():
        return f"{where} is not a directory"
    if not os.access(where, os.W_OK):
        return f"{where} is not writable"
    return None


def table_to_bag(columns: dict[str, np.ndarray], out: str | Path, storage: str = "mcap",
                 signals: str = "ep_bench/signals.yaml") -> int:
    """CSV columns (as :func:`read_csv` returns them) -> a rosbag2 bag with the sensor and
    command topics (sensor_msgs/JointState, SI), the inverse of :func:`bag_to_table`:
    the command of row k is stamped and received at sample k's time, as a lockstep
    recording holds it. No ROS install needed. Returns the number of messages."""
    from rosbags.typesys import Stores, get_typestore

    from hydraulics_hil.bag import BagWriter

    typestore = get_typestore(Stores.ROS2_JAZZY)
    joint_state = typestore.types["sensor_msgs/msg/JointState"]
    header = typestore.types["std_msgs/msg/Header"]
    stamp_type = typestore.types["builtin_interfaces/msg/Time"]
    table = load_signal_table(signals)
    groups = {table.topics["sensors"]: [s.name for s in table.of("sensor") if s.name in columns],
              table.topics["command"]: [s.name for s in table.of("command") if s.name in columns]}
    count = 0
    with BagWriter(out, storage=storage) as writer:
        for topic in groups:
            writer.add_topic(topic, "sensor_msgs/msg/JointState")
        for k, t in enumerate(columns["time"]):
            ns = int(round(float(t) * 1e9))
            for topic, names in groups.items():
                msg = joint_state(header=header(stamp=stamp_type(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                                                frame_id=""),
                                  name=names, position=np.array([columns[n][k] for n in names], dtype=float),
                                  velocity=np.empty(0), effort=np.empty(0))
                writer.write(topic, ns, bytes(typestore.serialize_cdr(msg, "sensor_msgs/msg/JointState")))
                count += 1
    return count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bag_to_csv", description="rosbag2 bag -> CSV of the signal table")
    parser.add_argument("bag")
    parser.add_argument("csv")
    parser.add_argument("--partial", action="store_true",
                        help="export what is readable of a damaged recording (and say what is left out, where)")
    parser.add_argument("--signals", default=None,
                        help="signal table of the recording (a plant's own: e.g. fixed_pump_line/signals.yaml; "
                             "default: the EP bench's, or the one plant's whose table names the bag's signals)")
    args = parser.parse_args(argv)
    damaged: list = []
    try:
        signals = args.signals or "ep_bench/signals.yaml"
        try:
            columns = bag_to_table(args.bag, partial=args.partial, damaged=damaged, signals=signals)
        except BagError as error:
            other = None if args.signals else _table_naming(str(error))
            if other is None:
                raise
            print(f"bag_to_csv: the signals are {other}'s (not the EP bench's): read with it", file=sys.stderr)
            signals, damaged = other, []
            columns = bag_to_table(args.bag, partial=args.partial, damaged=damaged, signals=signals)
        write_csv(columns, args.csv, signals)
    except (BagError, ValueError, OSError) as error:
        return fail("bag_to_csv", error)
    report_damage("bag_to_csv", args.bag, damaged, columns["time"])
    print(f"{args.csv}: {columns['time'].size} rows, {len(columns) - 1} signals, "
          f"{columns['time'][-1] - columns['time'][0]:.3f} s")
    return 0


def _table_naming(message: str) -> str | None:
    """The one plant's signal table (``config/<plant>/signals.yaml``) that names the signal
    an ``unknown signal name 'x'`` error is about (a recording of another plant read with the
    EP bench's table), or None."""
    import re

    from hydraulics_hil.paths import config_dir

    found = re.search(r"unknown signal name '([^']+)'", message)
    if not found:
        return None
    tables = [f"{path.parent.name}/signals.yaml" for path in sorted(config_dir().glob("*/signals.yaml"))]
    naming = [t for t in tables if found.group(1) in {s.name for s in load_signal_table(t).signals}]
    return naming[0] if len(naming) == 1 else None


def report_damage(prog: str, path, damaged: list, time: np.ndarray) -> None:
    """Say on stderr what a partial read left out of ``path``: how many damaged messages
    (the first few by record time and reason), unreadable parts, and the holes they leave
    in the sample times (gaps over 1.5 sample periods)."""
    if not damaged:
        return
    messages = [d for d in damaged if not math.isnan(d[0])]
    parts = [d for d in damaged if math.isnan(d[0]) and not d[2].startswith("the chunk of")]
    chunks = [d for d in damaged if math.isnan(d[0]) and d[2].startswith("the chunk of")]
    lines = [f"{prog}: warning: {path}: {len(messages)} damaged messages left out, {len(parts)} unreadable parts"
             + (f", {len(chunks)} damaged chunks left out" if chunks else "")]
    lines += [f"  at {t:.6f} s on {topic}: {why}" for t, topic, why in messages[:DAMAGE_SHOWN]]
    lines += [f"  {topic}: {why}" for _t, topic, why in parts + chunks]
    if time.size > 2:
        dt = np.diff(time)
        period = float(np.median(dt))
        holes = np.flatnonzero(dt > 1.5 * period)
        missing = float(np.sum(dt[holes] - period))
        lines.append(f"  {holes.size} holes in the sample times, {missing:.3f} s missing in all"
                     + (f", the longest {float(dt[holes].max() - period):.3f} s after {time[holes[np.argmax(dt[holes])]]:.3f} s"
                        if holes.size else ""))
    print("\n".join(lines), file=sys.stderr)


def main_to_bag(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="csv_to_bag", description="CSV of the signal table -> rosbag2 bag")
    parser.add_argument("csv")
    parser.add_argument("bag", help="bag directory to create (refused if it exists)")
    parser.add_argument("--storage", default="mcap", choices=("mcap", "sqlite3"))
    parser.add_argument("--signals", default="ep_bench/signals.yaml",
                        help="signal table of the recording (a plant's own: e.g. fixed_pump_line/signals.yaml)")
    args = parser.parse_args(argv)
    try:
        count = table_to_bag(read_csv(args.csv, args.signals), args.bag, args.storage, args.signals)
    except (BagError, ValueError, OSError) as error:
        return fail("csv_to_bag", error)
    print(f"{args.bag}: {count} messages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
