"""Command validation shared by every node that acts on a command.

A command is a set of named values from the signal table. The gate rejects
NaN/inf, out-of-range and unknown signals (counting each kind), keeps the last
good value of each signal, and falls back to the safe state when no good
command has arrived for ``timeout_s``.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np

from hydraulics_hil.signals import SignalTable


class CommandGate:
    """Validated, time-limited command state.

    Args:
        table: the signal table; its ``command`` signals define the layout.
        timeout_s: age after which the command is stale and the safe state
            applies; ``0`` or negative means never stale.
        initial: values to start from (default: the safe state).
    """

    def __init__(self, table: SignalTable, timeout_s: float,
                 initial: dict[str, float] | None = None) -> None:
        self.signals = table.of("command")
        self.names = tuple(s.name for s in self.signals)
        self._index = {name: i for i, name in enumerate(self.names)}
        self.safe = np.array([s.safe for s in self.signals], dtype=float)
        self.values = self.safe.copy()
        for name, value in (initial or {}).items():
            self.values[self._index[name]] = value
        self.timeout_s = float(timeout_s)
        if not math.isfinite(self.timeout_s):   # (NaN compares false: it would never be stale)
            raise ValueError(f"command timeout {timeout_s!r} s: must be a finite number (0: never stale)")
        self.last_good_time: float | None = None
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self.stale_events = 0
        self._was_stale = False

    def update(self, names: Sequence[str], values: Sequence[float], now: float,
               age_s: float | None = None) -> str | None:
        """Apply a command message. Returns None if accepted, else why it was rejected.

        A message is taken whole or not at all: one bad value rejects it. ``age_s``:
        how old the message is by its stamp [s] (None: unknown); one older than the
        timeout is rejected as ``stale`` (a queue somewhere held it back: acting on it
        would apply an old decision as if it were new).
        """
        if age_s is not None and self.timeout_s > 0 and age_s > self.timeout_s:
            return self._reject("stale")
        if len(names) != len(values):
            return self._reject("length_mismatch")
        indices = []
        for name, value in zip(names, values):
            i = self._index.get(name)
            if i is None:
                return self._reject("unknown_signal")
            if not math.isfinite(value):
                return self._reject("not_finite")
            signal = self.signals[i]
            if not signal.minimum <= value <= signal.maximum:
                return self._reject("out_of_range")
            indices.append(i)
        self.values[indices] = values
        self.accepted += 1
        self.last_good_time = now
        return None

    def _reject(self, reason: str) -> str:
        self.rejected[reason] += 1
        return reason

    def is_stale(self, now: float) -> bool:
        if self.timeout_s <= 0:
            return False
        return self.last_good_time is None or now - self.last_good_time > self.timeout_s

    def current(self, now: float) -> np.ndarray:
        """The command to act on now: last good values, or the safe state when stale."""
        stale = self.is_stale(now)
        if stale and not self._was_stale:
            self.stale_events += 1
        self._was_stale = stale
        return self.safe if stale else self.values

    def value(self, command: np.ndarray, name: str) -> float:
        return float(command[self._index[name]])
