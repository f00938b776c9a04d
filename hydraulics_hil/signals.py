"""A signal table (a plant's config/<plant>/signals.yaml; the EP bench's is the default):
names, SI units, ranges, directions.

Every topic field, CSV/bag column and CAN signal follows from this one table,
so they cannot drift apart.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from hydraulics_hil.paths import ConfigError, config_file, load_yaml

DIRECTIONS = ("sensor", "command")
ECHO_PREFIX = "applied_"   # applied_<command>: a sensor echoing the command the plant side applied
CYCLE = "rig_cycle"   # the rig's cycle count, unwrapped by the host link (the rig's own clock)


@dataclass(frozen=True)
class Signal:
    """One signal: ``name`` in SI ``unit``, valid in ``[minimum, maximum]``."""

    name: str
    direction: str
    unit: str
    minimum: float
    maximum: float
    description: str = ""
    safe: float | None = None  # safe-state value (commands only)
    can: str | None = None     # "MESSAGE.signal" in the rig's DBC file

    def in_range(self, value: float) -> bool:
        return math.isfinite(value) and self.minimum <= value <= self.maximum


@dataclass(frozen=True)
class SignalTable:
    """All signals, in file order, plus the topic names."""

    signals: tuple[Signal, ...]
    topics: dict[str, str]

    def by_name(self, name: str) -> Signal:
        for signal in self.signals:
            if signal.name == name:
                return signal
        raise KeyError(f"unknown signal {name!r}; known: {', '.join(self.names())}")

    def names(self, direction: str | None = None) -> tuple[str, ...]:
        return tuple(s.name for s in self.signals if direction in (None, s.direction))

    def of(self, direction: str) -> tuple[Signal, ...]:
        return tuple(s for s in self.signals if s.direction == direction)

    def echoes(self) -> dict[str, str]:
        """The sensors that echo a command the plant side applied: {sensor: command}."""
        commands = set(self.names("command"))
        return {s.name: s.name[len(ECHO_PREFIX):] for s in self.of("sensor")
                if s.name.startswith(ECHO_PREFIX) and s.name[len(ECHO_PREFIX):] in commands}

    def safe_command(self) -> dict[str, float]:
        """The command that puts the rig into its safe state."""
        return {s.name: float(s.safe) for s in self.of("command")}


def _parse(raw: object, source: Path) -> SignalTable:
    if not isinstance(raw, dict) or "signals" not in raw or "topics" not in raw:
        raise ConfigError(f"{source}: expected top-level keys 'topics' and 'signals'")
    signals = []
    seen: set[str] = set()
    for i, entry in enumerate(raw["signals"]):
        try:
            signal = Signal(
                name=str(entry["name"]), direction=str(entry["direction"]), unit=str(entry["unit"]),
                minimum=float(entry["min"]), maximum=float(entry["max"]),
                description=str(entry.get("description", "")),
                safe=None if entry.get("safe") is None else float(entry["safe"]),
                can=None if entry.get("can") is None else str(entry["can"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{source}: signal #{i} ({entry!r}) is malformed: {exc}") from exc
        if signal.direction not in DIRECTIONS:
            raise ConfigError(f"{source}: signal {signal.name!r}: direction must be one of {DIRECTIONS}")
        if not signal.minimum < signal.maximum:
            raise ConfigError(f"{source}: signal {signal.name!r}: min must be below max")
        if signal.direction == "command" and (signal.safe is None or not signal.in_range(signal.safe)):
            raise ConfigError(f"{source}: command {signal.name!r} needs a 'safe' value inside its range")
        if signal.name in seen:
            raise ConfigError(f"{source}: signal {signal.name!r} is listed twice")
        seen.add(signal.name)
        signals.append(signal)
    return SignalTable(signals=tuple(signals), topics={str(k): str(v) for k, v in raw["topics"].items()})


@lru_cache(maxsize=8)
def load_signal_table(path: str = "ep_bench/signals.yaml") -> SignalTable:
    """Load and check the signal table (cached per path).

    Raises:
        ConfigError: the file is missing or malformed.
    """
    return _parse(load_yaml(path), config_file(path))
