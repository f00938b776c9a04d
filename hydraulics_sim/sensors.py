"""What the rig's sensors make of the plant's outputs: the sensor effects
(delay, noise, quantisation, see :mod:`hydraulics_sim.effects`) applied to
the signals of the signal table, offline on whole runs or sample by sample."""
from __future__ import annotations

from collections import deque

import numba as nb
import numpy as np

from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.effects import EFFECTS
from hydraulics_sim.plants.ep_bench.model import JIT, OUTPUTS

SENSOR_EFFECTS = ("sensor_delay", "sensor_noise", "sensor_quantisation")  # order of the signal chain


class SensorModel:
    """Sensor chain for the signal-table sensors the bench provides.

    Args:
        settings: effect name -> its parameters (neutral values switch it off).
        dt: sample period [s].
        seed: noise seed (runs are reproducible).
    """

    def __init__(self, settings: dict[str, dict[str, float]], dt: float, seed: int = 0) -> None:
        table = load_signal_table()
        self.names = tuple(s.name for s in table.of("sensor") if s.name in OUTPUTS)
        self.columns = np.array([OUTPUTS.index(n) for n in self.names])
        self.ranges = np.array([[table.by_name(n).minimum, table.by_name(n).maximum] for n in self.names])
        # the range's columns as contiguous arrays (strided, the clip loop ran 3x slower)
        self._lo, self._hi = self.ranges[:, 0].copy(), self.ranges[:, 1].copy()
        self.settings = {name: {**EFFECTS[name].neutral(), **settings.get(name, {})} for name in SENSOR_EFFECTS}
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.delay_samples = int(round(self.settings["sensor_delay"]["delay_s"] / dt))
        self._buffer: deque[np.ndarray] = deque(maxlen=self.delay_samples + 1)

    def measure(self, outputs: np.ndarray) -> np.ndarray:
        """Whole run: plant outputs (T, n_outputs) -> measured signals (T, len(names))."""
        outputs = np.asarray(outputs, dtype=float)
        if outputs.ndim != 2 or outputs.shape[1] < len(OUTPUTS):   # (the compiled gather does not check)
            raise ValueError(f"plant outputs must be (T, {len(OUTPUTS)}) in the order of ep_bench.OUTPUTS, "
                             f"got {outputs.shape}")
        values = np.empty((outputs.shape[0], self.columns.size))   # the chain works in place
        _take_columns(outputs, self.columns, values)
        for name in SENSOR_EFFECTS:
            values = EFFECTS[name].apply(values, self.settings[name], self.dt, self.ranges, self.rng)
        return self.saturate(values, in_place=True)

    def saturate(self, values: np.ndarray, in_place: bool = False) -> np.ndarray:
        """A transducer reads no further than its range (the signal table's min/max),
        as the rig's sensors and the DBC do. ``in_place``: clip ``values`` itself (a
        fresh result costs its page faults on every call)."""
        if values.ndim != 2 or values.shape[1] != self._lo.size:   # (the compiled clip does not check)
            raise ValueError(f"measured signals must be (T, {self._lo.size}), got {values.shape}")
        if not in_place:
            values = np.array(values, dtype=float)
        _clip(values, self._lo, self._hi)
        return values

    def sample(self, outputs: np.ndarray) -> np.ndarray:
        """One sample at a time (the sim node): the same chain, delay by a ring buffer."""
        raw = np.asarray(outputs)[self.columns]
        self._buffer.append(raw)
        values = self._buffer[0][None, :].copy()  # the oldest: delay_samples ago (the first sample until then);
        # a copy: the effects work in place, and the buffer keeps the raw values
        for name in SENSOR_EFFECTS[1:]:
            values = EFFECTS[name].apply(values, self.settings[name], self.dt, self.ranges, self.rng)
        return self.saturate(values, in_place=True)[0]


@nb.njit(**JIT)
def _take_columns(outputs, columns, values):
    """``values[:] = outputs[:, columns]`` in one pass (numpy's fancy index: ~10 ns per sample)."""
    for t in range(outputs.shape[0]):
        for j in range(columns.shape[0]):
            values[t, j] = outputs[t, columns[j]]


@nb.njit(**JIT)
def _clip(values, lo, hi):
    """Each column of ``values`` into ``[lo, hi]`` in place, a NaN left NaN (as np.clip:
    a missing reading must not turn into a plausible one), one pass (np.clip ~20 ns per sample)."""
    for t in range(values.shape[0]):
        for j in range(values.shape[1]):
            v = values[t, j]
            v = lo[j] if v < lo[j] else v   # (NaN compares false both times; selects, no branches)
            values[t, j] = hi[j] if v > hi[j] else v
