"""Plants: one folder each (``plants/<name>/``), and this registry of their step-by-step
adapters for the sim node and the virtual rig. Pick one with the sim node's ``plant``
parameter or the virtual rig's ``--plant``; add one by writing its folder (a class with
the :class:`Plant` methods in its ``plant.py``; in its ``__init__.py`` the names of its
config files, ``SIGNALS``, ``DBC`` and ``BENCH``, and, for the gap diagnosis, ``DIAGNOSIS``:
its :class:`hydraulics_sim.diagnosis.model.DiagnosisModel`), its config files, and one
line in :data:`PLANTS` (or calling :func:`register_plant`).

The registry names the classes as ``module:Class`` and imports a plant only when it is
made, so that the solver and the other cores can import a plant's model without
importing every plant (and the plant adapters, which import the solver, in a cycle)."""
from __future__ import annotations

import importlib
from typing import NamedTuple, Protocol

import numpy as np


class Plant(Protocol):
    """What the sim node needs from a plant."""

    sensor_names: tuple[str, ...]   # order of :meth:`sensors`, names from the signal table
    command_names: tuple[str, ...]  # order of the ``command`` argument of :meth:`step`
    dither_command: str | None      # the command a valve amplifier dithers (None: no such valve)

    def reset(self) -> None: ...
    def step(self, command: np.ndarray, dt: float) -> None: ...
    def sensors(self) -> np.ndarray: ...


PLANTS: dict[str, str | type] = {
    "ep_bench": "hydraulics_sim.plants.ep_bench.plant:EPBenchPlant",
    "fixed_pump_line": "hydraulics_sim.plants.fixed_pump_line.plant:FixedPumpLine",
    "espcs": "hydraulics_sim.plants.espcs.plant:ESPCSPlant",
    "drive_train": "hydraulics_sim.plants.drive_train.plant:DriveTrainPlant",
    "excavator": "hydraulics_sim.plants.excavator.plant:ExcavatorPlant",
}


def plant_of(config, source: str = "bench file") -> str:
    """The plant a bench file is for (its ``plant`` key, default ``ep_bench``).

    Raises:
        ValueError: naming ``source``, when the plant is not in :data:`PLANTS`."""
    name = str(config.get("plant", "ep_bench"))
    if name not in PLANTS:
        raise ValueError(f"{source}: plant {name!r} is not a known plant ({', '.join(sorted(PLANTS))})")
    return name


def register_plant(name: str, cls: type | str) -> None:
    PLANTS[name] = cls


def plant_class(name: str) -> type:
    try:
        entry = PLANTS[name]
    except KeyError:
        raise KeyError(f"unknown plant {name!r}; available: {', '.join(sorted(PLANTS))}") from None
    if isinstance(entry, str):
        module, _, attribute = entry.partition(":")
        entry = getattr(importlib.import_module(module), attribute)
    return entry


def make_plant(name: str, params: dict) -> Plant:
    return plant_class(name)(params)


class PlantFiles(NamedTuple):
    """A plant's config files (names in config/): signal table, CAN protocol, default bench file."""

    signals: str
    dbc: str
    bench: str


def plant_package(name: str):
    """Plant ``name``'s package (``plants/<name>/__init__.py``), without importing its model."""
    try:
        entry = PLANTS[name]
    except KeyError:
        raise KeyError(f"unknown plant {name!r}; available: {', '.join(sorted(PLANTS))}") from None
    module = entry.partition(":")[0] if isinstance(entry, str) else entry.__module__
    return importlib.import_module(module.rsplit(".", 1)[0])


def plant_files(name: str) -> PlantFiles:
    """The config files plant ``name``'s package declares (``SIGNALS``, ``DBC``, ``BENCH``),
    read without importing its model."""
    package = plant_package(name)
    missing = [k for k in ("SIGNALS", "DBC", "BENCH") if not hasattr(package, k)]
    if missing:
        raise KeyError(f"plant {name!r}: its package {package.__name__} does not name its {', '.join(missing)}")
    return PlantFiles(package.SIGNALS, package.DBC, package.BENCH)
