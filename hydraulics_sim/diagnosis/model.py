"""The plant contract of the gap diagnosis: what a plant declares so that the stages
(prepare, noise floor, locate, fit, select, how far) run on its recordings.

A plant provides a subclass of :class:`DiagnosisModel` in ``plants/<name>/diagnosis.py``
and names it in its package (``DIAGNOSIS = "module:Class"``); :func:`model_for` builds
it from a bench file. Nothing in :mod:`hydraulics_sim.diagnosis` names a plant's states
or parameters: they come through this class.
"""
from __future__ import annotations

import importlib
from collections.abc import Mapping

import numpy as np


class DiagnosisModel:
    """One plant as the diagnosis sees it, built from a bench file.

    Attributes a subclass sets:
        plant: the plant's name (``plants.PLANTS``).
        inputs: the replay's command signals, in the order of its input columns.
        assumed_commands: command -> (value held when not recorded, what that means).
        required_sensors: signals without which a recording cannot be judged.
        sensor_names: the measurable outputs (signal-table names), in the order of
            :meth:`output_columns` and :meth:`sensor_ranges`.
        pressure_signal: the plant's main pressure (the regime map's axis, the mean pressure
            of the worst windows); None: none.
        alignment_signal: the signal the global command-to-sensor lag is read from when
            recorded (the best-known dynamics, moved by no effect); None: all signals.
        offset_from_echo: the plant has no such signal, and its plant side echoes every
            command in the cycle of the sensors it samples: a recording with every command
            echoed is replayed on that cycle, so its global offset is 0 and not searched
            (against the nominal replay, any effect that delays a response biases it). A
            channel's own lag is still read (stage locate, stage delays).
        excitation: (command, least std) pairs: a recording in which none of them moves
            this much has nothing to diagnose from.
        physics: nominal parameter name -> value (SI), as the bench file says.
        parameter_index: parameter name -> its slot in :meth:`parameter_vector`.
        effects: effect name -> its class (``parameters``: the neutral values, ``enters``).
        enabled: the effects the sim has on.
        effect_settings: effect -> its parameters as configured (a fit's scale 1).
        signed_effects: effects whose magnitude may be negative.
        recalibrated: nominal parameter -> (low, high) factor band a rig's value may take
            when the bench file has no ``tolerances``.
        out_width: columns of :meth:`simulate_into`'s output.
        commands_from_echo: a command missing from the recording (the command topic recorded
            late) is taken from the plant side's echo of it (``applied_<command>``) where that
            echo is complete.
        sample_period_s: the plant side's fixed step, when it has one [s]: a recording whose
            stamps' median step is within 0.5 % of it is put on it, row by row; None: the
            stamps' median.
        periodic: effect -> (shaft speed signal, order parameter): effects that are a line
            at a fixed order of a shaft's rotation, judged in the frequency domain
            (:mod:`hydraulics_sim.diagnosis.periodic`), not on the time-domain residual.
    """

    plant: str
    inputs: tuple[str, ...]
    assumed_commands: Mapping[str, tuple[float, str]] = {}
    required_sensors: tuple[str, ...] = ()
    sensor_names: tuple[str, ...]
    alignment_signal: str | None = None
    offset_from_echo: bool = False
    pressure_signal: str | None = None
    excitation: tuple[tuple[str, float], ...] = ()
    physics: Mapping[str, float]
    parameter_index: Mapping[str, int]
    effects: Mapping[str, type]
    enabled: tuple[str, ...] = ()
    effect_settings: Mapping[str, Mapping[str, float]] = {}
    signed_effects: frozenset[str] = frozenset()
    recalibrated: Mapping[str, tuple[float, float]] = {}
    out_width: int
    sample_period_s: float | None = None
    commands_from_echo: bool = False
    periodic: Mapping[str, tuple[str, str]] = {}

    def effect_values(self, name: str) -> dict[str, float]:
        """An effect's parameters as the sim runs it (configured if on, else neutral)."""
        raise NotImplementedError

    def parameter_vector(self) -> np.ndarray:
        """The sim's parameter vector (nominal values and the effects on)."""
        raise NotImplementedError

    def output_columns(self) -> np.ndarray:
        """The column of each of :attr:`sensor_names` in :meth:`simulate_into`'s output."""
        raise NotImplementedError

    def sensor_ranges(self) -> np.ndarray:
        """(len(sensor_names), 2) transducer ranges [SI]: what the rig can read."""
        raise NotImplementedError

    def initial_state(self, measured: np.ndarray, signals: tuple[str, ...], dt: float) -> np.ndarray:
        """The replay's initial state from the recording's first samples (``measured``
        (T, len(signals))) and the bench file's initial values for the rest."""
        raise NotImplementedError

    def rest_samples(self, inputs: np.ndarray) -> int | None:
        """How many first samples show the plant still at rest before the commands
        (``inputs`` (T-1, len(inputs))) set it moving: :meth:`initial_state` then reads only
        those. None (the default): it reads its own window from the start."""
        return None

    def initial_state_std(self, signals: tuple[str, ...], noise: np.ndarray, dt: float, n_states: int) -> np.ndarray:
        """Standard deviation of each state of :meth:`initial_state` given the sensor
        noise std per signal (0 for a state not read from a signal)."""
        raise NotImplementedError

    def simulate_into(self, y0: np.ndarray, inputs: np.ndarray, params: np.ndarray, dt: float,
                      out: np.ndarray) -> None:
        """Replays of parameter sets ``params`` (B, P) from ``y0`` (B, n) under ``inputs``
        (T, len(inputs)); ``out`` (B, T, out_width) gets the outputs after each step."""
        raise NotImplementedError

    def regimes(self, rig: dict[str, np.ndarray], inputs: np.ndarray, dt: float) -> dict[str, np.ndarray]:
        """Operating-regime labels (variable -> per-sample strings) for the WHERE stage;
        none by default."""
        return {}

    def map_axis(self, rig: dict[str, np.ndarray]) -> tuple[np.ndarray, str, np.ndarray] | None:
        """The report's regime map's second variable beside the pump pressure: (values per
        sample, axis label with unit, bin edges); None: no map."""
        return None


class BenchDiagnosis(DiagnosisModel):
    """A :class:`DiagnosisModel` over a plant's bench object (its ``physics``, ``enabled``,
    ``effect_settings``, ``effect_values()`` and ``parameter_vector()``) whose outputs
    begin with its sensors, in ``sensor_names`` order, and whose transducer ranges are
    those of the signal table ``signals`` (a config file name)."""

    signals: str

    def __init__(self, bench) -> None:
        from hydraulics_hil.signals import load_signal_table

        self.bench = bench
        self.physics = bench.physics
        self.enabled = bench.enabled
        self.effect_settings = bench.effect_settings
        table = load_signal_table(self.signals)
        self._ranges = np.array([[table.by_name(n).minimum, table.by_name(n).maximum] for n in self.sensor_names])

    def effect_values(self, name: str) -> dict[str, float]:
        return self.bench.effect_values(name)

    def parameter_vector(self) -> np.ndarray:
        return self.bench.parameter_vector()

    def output_columns(self) -> np.ndarray:
        return np.arange(len(self.sensor_names))

    def sensor_ranges(self) -> np.ndarray:
        return self._ranges


def median_state_std(state_of: Mapping[str, int], signals: tuple[str, ...], noise: np.ndarray, dt: float,
                     n_states: int, window_s: float) -> np.ndarray:
    """:meth:`DiagnosisModel.initial_state_std` of states each read as the median of a
    signal's first ``window_s`` (``state_of``: signal -> state): 1.2533 sigma / sqrt(n) for
    a median of n samples (its asymptotic efficiency for normal noise), 0 for the rest."""
    std = np.zeros(n_states)
    n = max(1, int(round(window_s / dt)))
    for name, state in state_of.items():
        if name in signals:
            std[state] = 1.2533 / np.sqrt(n) * noise[signals.index(name)]
    return std


def model_for(raw: Mapping, source: str, effects: list[str] | None = None) -> DiagnosisModel:
    """The diagnosis model of the plant a bench file is for (its ``plant`` key, default
    ``ep_bench``), built from the file's contents ``raw``."""
    from hydraulics_sim.diagnosis.recording import DiagnosisError
    from hydraulics_sim.plants import plant_of, plant_package

    try:
        name = plant_of(raw, source)
    except ValueError as error:
        raise DiagnosisError(str(error)) from None
    package = plant_package(name)
    entry = getattr(package, "DIAGNOSIS", None)
    if entry is None:
        raise DiagnosisError(f"{source}: plant {name!r} has no gap diagnosis (its package names no DIAGNOSIS)")
    module, _, attribute = entry.partition(":")
    return getattr(importlib.import_module(module), attribute).from_mapping(raw, source, effects)
