"""Plant registry: name -> plant class. Pick one with the sim node's ``plant``
parameter; add one by writing a class with the :class:`Plant` methods and
registering it here (or calling :func:`register_plant`)."""
from __future__ import annotations

from typing import Protocol

import numpy as np

from hydraulics_sim.plants.ep_bench import EPBenchPlant
from hydraulics_sim.plants.fixed_pump_line import FixedPumpLine


class Plant(Protocol):
    """What the sim node needs from a plant."""

    sensor_names: tuple[str, ...]   # order of :meth:`sensors`, names from the signal table
    command_names: tuple[str, ...]  # order of the ``command`` argument of :meth:`step`

    def reset(self) -> None: ...
    def step(self, command: np.ndarray, dt: float) -> None: ...
    def sensors(self) -> np.ndarray: ...


PLANTS: dict[str, type] = {"ep_bench": EPBenchPlant, "fixed_pump_line": FixedPumpLine}


def register_plant(name: str, cls: type) -> None:
    PLANTS[name] = cls


def make_plant(name: str, params: dict) -> Plant:
    try:
        cls = PLANTS[name]
    except KeyError:
        raise KeyError(f"unknown plant {name!r}; available: {', '.join(sorted(PLANTS))}") from None
    return cls(params)
