"""What a rig's sensors make of a plant's outputs: the sensor effects (transport delay,
noise, quantisation), each a registry entry a plant adds to its own effects, applied to
the sensors of the plant's signal table, offline on whole runs or sample by sample. Any
plant: the outputs' names and the table are the caller's."""
from __future__ import annotations

import math
from collections import deque

import numba as nb
import numpy as np

from hydraulics_hil.signals import SignalTable
from hydraulics_sim.compiled import JIT
from hydraulics_sim.effect import Effect

class SensorEffect(Effect):
    kind = "sensor"

    @classmethod
    def apply(cls, values: np.ndarray, settings: dict[str, float], dt: float, ranges: np.ndarray,
              rng: np.random.Generator) -> np.ndarray:
        """Transform measured signals ``values`` (T, n_signals); ``ranges`` (n_signals, 2).
        May work in place (``values`` is the chain's own array) and returns the result."""
        raise NotImplementedError


class SensorDelay(SensorEffect):
    name = "sensor_delay"
    enters = "every measured signal: transport delay (whole samples)"
    source = "bench electronics"
    parameters = {"delay_s": 0.0}

    @classmethod
    def apply(cls, values, settings, dt, ranges, rng):
        n = int(round(settings["delay_s"] / dt))
        if n <= 0:
            return values
        values[n:] = values[:-n]   # (numpy copies overlapping slices as if through a buffer)
        values[:n] = values[0]     # rows before n are untouched by the shift
        return values


class SensorNoise(SensorEffect):
    name = "sensor_noise"
    enters = "every measured signal: white Gaussian noise, std = relative_std * signal range"
    source = "bench electronics"
    parameters = {"relative_std": 0.0}

    @classmethod
    def apply(cls, values, settings, dt, ranges, rng):
        relative_std = settings["relative_std"]
        if not relative_std > 0.0:   # (0, negative or NaN: off; the signal table's ranges are positive)
            return values
        std = relative_std * (ranges[:, 1] - ranges[:, 0])
        _add_scaled(values, standard_normal(rng, values.size), std)
        return values


# Below this many draws, numpy's ziggurat (one call) is quicker than the transform's passes
# (the sim node draws one sample's 12 at a time).
BOX_MULLER_MIN_DRAWS = 1024


def standard_normal(rng: np.random.Generator, size: int) -> np.ndarray:
    """``size`` independent standard normal draws (float32 for large ``size``).

    Large sizes by the Box-Muller transform (Box, Muller, Ann. Math. Statist. 29 (1958)
    610-611: ``sqrt(-2 ln u) (cos 2 pi v, sin 2 pi v)`` of two uniforms on (0, 1] x [0, 1),
    exact), numpy's float32 log/sin/cos running vectorised: 5.5 ns per draw on the VM of
    session 13 against 10.9 for ``rng.standard_normal`` (float64 ziggurat; float32 9.8).
    Both uniforms of a pair come as 24-bit fractions of one raw 64-bit word of ``rng``'s
    bit generator (``random_raw``: one call instead of two float32 ``random`` calls, which
    draw a 32-bit word per uniform; 2 x 47 against 53 us for 12,000 pairs here); 24 bits
    bound a draw to 5.77 sigma (a sensor's noise beyond it: 8e-9 of the samples)."""
    if size < BOX_MULLER_MIN_DRAWS:
        return rng.standard_normal(size)
    half = (size + 1) // 2
    radius = np.empty(half, dtype=np.float32)
    draws = np.empty(2 * half, dtype=np.float32)
    _uniform_pairs(rng.bit_generator.random_raw(half), radius, draws[half:])
    np.log(radius, out=radius)
    np.cos(draws[half:], out=draws[:half])
    np.sin(draws[half:], out=draws[half:])
    _scale_by_radius(radius, draws)
    return draws[:size]


_FRACTION_24 = np.float32(2.0 ** -24)
_ANGLE_24 = np.float32(2.0 * math.pi * 2.0 ** -24)
_LOW_24 = np.uint64(0xFFFFFF)
_HIGH_SHIFT = np.uint64(40)


@nb.njit(**JIT)
def _uniform_pairs(raw, radius, angle):
    """From each 64-bit word: ``radius`` = (top 24 bits + 1) 2^-24 on (0, 1] (the log stays
    finite), ``angle`` = (low 24 bits) 2 pi 2^-24 on [0, 2 pi), float32 (both exact)."""
    for k in range(raw.shape[0]):
        bits = raw[k]
        radius[k] = np.float32((bits >> _HIGH_SHIFT) + np.uint64(1)) * _FRACTION_24
        angle[k] = np.float32(bits & _LOW_24) * _ANGLE_24


@nb.njit(**JIT)
def _scale_by_radius(log_u, draws):
    """``draws[k] *= sqrt(-2 log_u[k])``, ``draws[h + k]`` likewise (h = log_u's length):
    the Box-Muller radius on its cos and sin halves, one pass."""
    h = log_u.shape[0]
    for k in range(h):
        r = np.sqrt(np.float32(-2.0) * log_u[k])
        draws[k] *= r
        draws[h + k] *= r


@nb.njit(**JIT)
def _add_scaled(values, noise, std):
    """``values[t, j] += std[j] * noise[t n + j]`` in place, one pass (numpy: a product
    array and an add)."""
    n = values.shape[1]
    for t in range(values.shape[0]):
        for j in range(n):
            values[t, j] += std[j] * noise[t * n + j]


class SensorQuantisation(SensorEffect):
    name = "sensor_quantisation"
    enters = "every measured signal: ADC with the given bits over the signal range (0 = off)"
    source = "bench electronics"
    parameters = {"bits": 0.0}

    @classmethod
    def apply(cls, values, settings, dt, ranges, rng):
        bits = int(settings["bits"])
        if bits <= 0:
            return values
        lsb = (ranges[:, 1] - ranges[:, 0]) / (2 ** bits - 1)
        _quantise(values, np.ascontiguousarray(ranges[:, 0]), lsb, 1.0 / lsb)   # (contiguous: a strided lo
        # keeps the loop from vectorising, 3x slower)
        return values


@nb.njit(**JIT)
def _quantise(values, lo, lsb, per_lsb):
    """``lo + round((v - lo) / lsb) lsb`` (round half to even) in place, one pass, the
    division as a product with ``per_lsb = 1 / lsb`` (in numpy five passes: 30 of 250 ns
    per sample of the sensor chain; one pass dividing 19, multiplying 7)."""
    for t in range(values.shape[0]):
        for j in range(values.shape[1]):
            values[t, j] = lo[j] + np.rint((values[t, j] - lo[j]) * per_lsb[j]) * lsb[j]


# the sensor effects, in the order of the signal chain
SENSOR_EFFECTS: dict[str, type[SensorEffect]] = {
    cls.name: cls for cls in (SensorDelay, SensorNoise, SensorQuantisation)}




class SensorModel:
    """Sensor chain for the signal-table sensors a plant's outputs provide.

    Args:
        settings: effect name -> its parameters (neutral values switch it off).
        dt: sample period [s].
        seed: noise seed (runs are reproducible).
        outputs: the plant's output names, in the order of its output vector.
        table: the plant's signal table (its sensors, their ranges).
    """

    def __init__(self, settings: dict[str, dict[str, float]], dt: float, seed: int = 0, *,
                 outputs: tuple[str, ...], table: SignalTable) -> None:
        self.outputs = tuple(outputs)
        self.names = tuple(s.name for s in table.of("sensor") if s.name in self.outputs)
        self.columns = np.array([self.outputs.index(n) for n in self.names])
        self.ranges = np.array([[table.by_name(n).minimum, table.by_name(n).maximum] for n in self.names])
        # the range's columns as contiguous arrays (strided, the clip loop ran 3x slower)
        self._lo, self._hi = self.ranges[:, 0].copy(), self.ranges[:, 1].copy()
        self.settings = {name: {**cls.neutral(), **settings.get(name, {})} for name, cls in SENSOR_EFFECTS.items()}
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.delay_samples = int(round(self.settings["sensor_delay"]["delay_s"] / dt))
        self._buffer: deque[np.ndarray] = deque(maxlen=self.delay_samples + 1)

    def measure(self, outputs: np.ndarray) -> np.ndarray:
        """Whole run: plant outputs (T, n_outputs) -> measured signals (T, len(names))."""
        outputs = np.asarray(outputs, dtype=float)
        if outputs.ndim != 2 or outputs.shape[1] < len(self.outputs):   # (the compiled gather does not check)
            raise ValueError(f"plant outputs must be (T, {len(self.outputs)}) in the order of the plant's outputs, "
                             f"got {outputs.shape}")
        values = np.empty((outputs.shape[0], self.columns.size))   # the chain works in place
        _take_columns(outputs, self.columns, values)
        for name, cls in SENSOR_EFFECTS.items():
            values = cls.apply(values, self.settings[name], self.dt, self.ranges, self.rng)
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
        for name, cls in list(SENSOR_EFFECTS.items())[1:]:
            values = cls.apply(values, self.settings[name], self.dt, self.ranges, self.rng)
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
