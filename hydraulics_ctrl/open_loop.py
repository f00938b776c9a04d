"""Open-loop commands for any plant, without ROS: the plant's identification scenario
(``SCENARIO`` in its package, ``plants/<name>/__init__.py``) as whole command messages
of its signal table, one row per period, then the safe command. The open-loop node
(``open_loop_node``) publishes them as the plant's authorised controller, so that a
plant without a closed-loop controller (the fixed pump line) can be run, recorded and
diagnosed as a rig would be."""
from __future__ import annotations

import importlib
import math

import numpy as np

from hydraulics_hil.signals import SignalTable


def plant_scenario(plant: str):
    """Plant ``plant``'s scenario function ``(duration [s], dt [s], seed) -> (T, inputs)``
    and the command names of its columns (the plant's ``command_names``)."""
    from hydraulics_sim.plants import plant_class, plant_package

    package = plant_package(plant)
    entry = getattr(package, "SCENARIO", None)
    if not entry:
        raise KeyError(f"plant {plant!r}: its package {package.__name__} names no SCENARIO")
    module, _, function = entry.partition(":")
    return getattr(importlib.import_module(module), function), tuple(plant_class(plant).command_names)


class OpenLoopCommands:
    """The commands of a scenario (T, n) with column ``names``, one row per ``period_s``,
    checked against the signal ``table``: the columns are the table's commands, no more
    and no fewer (a command is whole), every value finite and in range. ``at(t)``: the whole command at ``t`` [s] from the start (by
    the table's command order); after the last row, the safe command."""

    def __init__(self, table: SignalTable, names: tuple[str, ...], rows: np.ndarray, period_s: float) -> None:
        if not period_s > 0 or not math.isfinite(period_s):
            raise ValueError(f"period must be finite and positive, got {period_s!r}")
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != len(names) or rows.shape[0] == 0:
            raise ValueError(f"scenario rows must be (T > 0, {len(names)}), got {rows.shape}")
        self.names = table.names("command")
        unknown = [n for n in names if n not in self.names]
        missing = [n for n in self.names if n not in names]
        if unknown or missing:
            raise ValueError(f"scenario columns {list(names)} do not match the signal table's commands "
                             f"{list(self.names)} (unknown {unknown}, missing {missing})")
        order = [names.index(n) for n in self.names]
        self.rows = rows[:, order]
        for j, name in enumerate(self.names):
            signal = table.by_name(name)
            bad = ~np.isfinite(self.rows[:, j]) | (self.rows[:, j] < signal.minimum) | (self.rows[:, j] > signal.maximum)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(f"scenario {name} = {float(self.rows[k, j]):g} {signal.unit} at row {k} is outside "
                                 f"[{signal.minimum:g}, {signal.maximum:g}]")
        self.period_s = float(period_s)
        safe = table.safe_command()
        self.safe = np.array([safe[n] for n in self.names])

    @property
    def duration_s(self) -> float:
        return self.rows.shape[0] * self.period_s

    def finished(self, t: float) -> bool:
        return t >= self.duration_s

    def at(self, t: float) -> np.ndarray:
        """The command at ``t`` [s] from the start (row floor(t / period)); safe before 0 and after the end."""
        k = math.floor(t / self.period_s + 1e-9)
        if k < 0 or k >= self.rows.shape[0]:
            return self.safe
        return self.rows[k]

    @classmethod
    def for_plant(cls, plant: str, table: SignalTable, duration_s: float, period_s: float,
                  seed: int = 0) -> OpenLoopCommands:
        """The plant's own identification scenario of ``duration_s`` at ``period_s``."""
        if not duration_s > 0 or not math.isfinite(duration_s):
            raise ValueError(f"duration must be finite and positive, got {duration_s!r}")
        function, names = plant_scenario(plant)
        return cls(table, names, function(duration_s, period_s, seed), period_s)
