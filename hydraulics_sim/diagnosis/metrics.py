"""Residual bookkeeping shared by every stage: signal scales, the sensor-noise
floor, the noise-corrected gap, the time alignment, and the split into
training and held-out windows.

The **gap** of a signal is its normalised RMS residual *beyond what a perfect
model would leave*: ``g = sqrt(max(MSE - floor - z se, 0))`` (normalised by the
signal's recorded span, 0.5 to 99.5 percentile), where ``floor`` is the mean
residual of fake rigs that *are* the nominal sim (:meth:`Scorer.set_floor`: the
replay from initial states drawn within the estimate's uncertainty, plus white
noise of the level read from the residual's spectrum, scored as the rig is) and
``se`` the spread of a perfect model's MSE around it. The total gap is the RMS of the signals'
gaps. A sim that matches the rig up to sensor noise has a gap near zero.

The MSE is pooled over 0.5 s windows, and one window counts at most WINDOW_CAP
times the median window's MSE of that signal (:meth:`Scorer.capped`; the floor's
fakes are pooled the same way, and so is the training loss every fit minimises). An
event on a knife's edge (the spool leaving its stop, a cylinder chamber chattering at
its relief) comes tens of ms earlier or later for a change of a nominal value far
inside its tolerance: on a no-effect variant-rig case one such held-out window held
2/3 of the nominal-value fit's residual (its MSE 50x the other windows'), the fit had
traded it for two training windows of the same kind, and the held-out gap read 2.6 %
where the rig's own values give 0.76 % (with the cap: 0.76 % and 0.43 %). The price:
a departure confined to less than half of the windows counts at most the cap (a real
one still reads as a gap, but not at its full size), so read where it is in WHERE.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numba as nb
import numpy as np
import scipy.fft
from scipy import signal as sps

from hydraulics_sim.diagnosis.recording import DiagnosisError, Prepared

NOISE_BAND = (0.4, 1.0)  # fraction of Nyquist over which the residual's white floor is read
FLOOR_DRAWS = 8          # fake rigs averaged for the floor (Scorer.set_floor)
FLOOR_Z = 2.0            # a gap counts once the excess MSE exceeds this many standard errors of the floor
WINDOW_CAP = 10.0        # one window's MSE counts at most this many times the median window's (Scorer.capped)


def noise_std(residual: np.ndarray, dt: float) -> np.ndarray:
    """Std of white sensor noise in each column of ``residual`` (T, n): the median
    of the Welch PSD over the top of the band (robust to narrow lines such as
    ripple or dither harmonics) times the bandwidth (one-sided PSD = 2 sigma^2 dt)."""
    fs = 1.0 / dt
    f, psd = sps.welch(residual - residual.mean(axis=0), fs=fs, nperseg=min(256, residual.shape[0]), axis=0)
    band = (f >= NOISE_BAND[0] * fs / 2) & (f <= NOISE_BAND[1] * fs / 2)
    return np.sqrt(np.median(psd[band], axis=0) * fs / 2.0)


RESOLUTION_LIMITED = 0.5   # a channel whose consecutive samples repeat this often reads at its resolution


def resolution_noise(values: np.ndarray) -> np.ndarray:
    """The quantisation noise of each column of ``values`` (T, n) that is resolution-limited
    (its consecutive samples equal more than RESOLUTION_LIMITED of the time: a slowly moving
    signal over a coarse CAN step), ``q / sqrt(12)`` with ``q`` its smallest step; 0 for the
    others. Such a channel's quantisation error is a slow sawtooth, not white, so
    :func:`noise_std` misses it (a low side moving 30 kPa over a 500 Pa step read 0.7 % of its
    range as a gap)."""
    out = np.zeros(values.shape[1])
    steps = np.abs(np.diff(values, axis=0))
    for j in range(values.shape[1]):
        moved = steps[:, j][steps[:, j] > 0]
        if moved.size and np.mean(steps[:, j] == 0) > RESOLUTION_LIMITED:
            out[j] = float(np.min(moved)) / np.sqrt(12.0)
    return out


def signal_range(values: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Recorded span of each column (0.5-99.5 percentile), at least 20 noise stds."""
    span = np.percentile(values, 99.5, axis=0) - np.percentile(values, 0.5, axis=0)
    return np.maximum(span, np.maximum(20.0 * noise, 1e-12))


@dataclass
class Alignment:
    """Rig sample ``j + 1 + lag`` is compared with sim sample ``j`` (sim row j follows
    command row j). ``lag > 0``: the rig's sensors lag the commands more than the sim says."""

    lag: int
    offset_s: float                # sub-sample estimate [s]
    signal: str                    # the signal it was read from
    curve: np.ndarray              # (lags, cost) searched

    def slices(self, n_rows: int) -> tuple[slice, slice]:
        """(sim slice, rig slice) of equal length for a recording of ``n_rows`` rows."""
        lo = max(0, -1 - self.lag)
        hi = min(n_rows - 2, n_rows - 2 - self.lag)
        return slice(lo, hi + 1), slice(lo + 1 + self.lag, hi + 2 + self.lag)


def align(prepared: Prepared, sim: np.ndarray, signal: str | None = None, max_lag_s: float = 0.05) -> Alignment:
    """Estimate the time offset between the recorded commands and sensors against the
    nominal sim ``sim`` (T-1, n_signals). Read from ``signal`` when it is recorded and
    moves (the plant's best-known dynamics that no effect moves: the EP bench's coil
    current, its RL circuit of seed 002 (11)), else from all signals together."""
    n = prepared.time.size
    use = [prepared.signals.index(signal)] if signal in prepared.signals else list(range(sim.shape[1]))
    if signal in prepared.signals and np.std(prepared.measured[:, use[0]]) < 1e-3:
        use = list(range(sim.shape[1]))
    scale = np.std(prepared.measured[:, use], axis=0) + 1e-12
    max_lag = int(round(max_lag_s / prepared.dt))
    lags = np.arange(-max_lag, max_lag + 1)
    cost = np.empty(lags.size)
    for i, lag in enumerate(lags):
        a = Alignment(int(lag), 0.0, "", np.empty(0))
        s_sim, s_rig = a.slices(n)
        d = (prepared.measured[s_rig][:, use] - sim[s_sim][:, use]) / scale
        cost[i] = np.mean(d * d)
    best = int(np.argmin(cost))
    offset = float(lags[best])
    if 0 < best < lags.size - 1:  # parabola through the minimum
        c0, c1, c2 = cost[best - 1:best + 2]
        denom = c0 - 2 * c1 + c2
        if denom > 0:
            offset += 0.5 * (c0 - c2) / denom
    name = prepared.signals[use[0]] if len(use) == 1 else "all signals"
    return Alignment(int(lags[best]), offset * prepared.dt, name, np.column_stack([lags * prepared.dt, cost]))


CHANNEL_LAG_MAX_S = 0.02      # the search span of a channel's own lag, each way [s]
CHANNEL_LAG_MIN_SAMPLES = 2   # a channel lag reported: at least this many samples ...
CHANNEL_LAG_GAIN = 0.5        # ... and its residual at least this much smaller shifted


@dataclass
class ChannelLag:
    """A channel's own time offset against the nominal sim, after the global alignment."""

    signal: str
    lag_s: float                  # > 0: the recorded channel lags the sim [s] (sub-sample)
    residual_ratio: float         # mean squared residual shifted / unshifted (< 1: the shift explains some)
    clear: bool                   # at least CHANNEL_LAG_MIN_SAMPLES, and the residual CHANNEL_LAG_GAIN smaller


def channel_lags(signals: tuple[str, ...], rig: np.ndarray, sim: np.ndarray, dt: float, keep: np.ndarray,
                 max_lag_s: float = CHANNEL_LAG_MAX_S) -> list[ChannelLag]:
    """Each channel's lag against the nominal sim (``rig``, ``sim``: the aligned (N,
    n_signals) arrays; ``keep`` masks out the warm-up): the shift of the recorded channel
    alone that minimises its mean squared residual, refined by a parabola. A sensor or
    transport delay on one channel shows as a clear lag on that channel only; so does a
    dynamic slower than modelled (entrained air delays a pressure build-up), which is why
    a lag is reported, not removed."""
    max_lag = max(1, int(round(max_lag_s / dt)))
    start = int(np.argmax(keep)) if keep.any() else 0
    n = rig.shape[0] - start - 2 * max_lag
    out = []
    if n < 10 * max_lag:
        return out
    lags = np.arange(-max_lag, max_lag + 1)
    for j, name in enumerate(signals):
        base = sim[start + max_lag:start + max_lag + n, j]
        cost = np.array([np.mean((rig[start + max_lag + lag:start + max_lag + lag + n, j] - base) ** 2)
                         for lag in lags])
        best = int(np.argmin(cost))
        offset = float(lags[best])
        if 0 < best < lags.size - 1:
            c0, c1, c2 = cost[best - 1:best + 2]
            denom = c0 - 2 * c1 + c2
            if denom > 0:
                offset += 0.5 * (c0 - c2) / denom
        zero = cost[max_lag]
        ratio = float(cost[best] / zero) if zero > 0 else 1.0
        out.append(ChannelLag(name, offset * dt, ratio,
                              abs(int(lags[best])) >= CHANNEL_LAG_MIN_SAMPLES and ratio <= CHANNEL_LAG_GAIN))
    return out


LATENCY_MAX_SAMPLES = 1.5    # a channel's own lag up to this is its transducer's latency ...
LATENCY_GAIN = 0.8           # ... when the shift takes at least 20 % off its residual
LATENCY_MIN_SAMPLES = 0.1    # (a smaller one is left alone)


LATENCY_PAD = 512            # samples held at each end around the FFT shift (its wrap-around far away)


def fractional_advance(x: np.ndarray, samples: np.ndarray | float) -> np.ndarray:
    """``x(k + h)`` for each column of ``x`` (N, n) and its shift ``h`` [samples, fraction
    allowed]: a phase ramp on the FFT (an all-pass, so white noise keeps its power and
    the noise floor its meaning; linear interpolation halved a channel's noise at half a
    sample), the ends held over LATENCY_PAD samples so that the wrap-around stays far
    from the data."""
    n = x.shape[0]
    padded = np.pad(x, ((LATENCY_PAD, LATENCY_PAD), (0, 0)), mode="edge")
    m = scipy.fft.next_fast_len(padded.shape[0])
    spectrum = np.fft.rfft(padded, n=m, axis=0)
    ramp = np.exp(2j * np.pi * np.fft.rfftfreq(m)[:, None] * np.broadcast_to(samples, (x.shape[1],))[None, :])
    return np.fft.irfft(spectrum * ramp, n=m, axis=0)[LATENCY_PAD:LATENCY_PAD + n]


def remove_latencies(signals: tuple[str, ...], rig: np.ndarray, sim: np.ndarray, keep: np.ndarray,
                     dt: float, noise: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
    """Shift each channel by its transducer's latency back onto the sim's time base: the
    fractional shift within +-LATENCY_MAX_SAMPLES (0.05-sample steps,
    :func:`fractional_advance`) that minimises the channel's squared residual against the
    nominal ``sim`` over ``keep``, applied when it takes LATENCY_GAIN off that residual
    beyond the white ``noise`` (std per channel; a shift cannot remove noise).
    Every channel of a real rig has one (its anti-alias filter, its slot in the frame
    cycle): at 1 kHz, 0-1 ms on each channel left the variant rig's true-nominal sim
    0.69 % of range off, more than a weak effect. Larger lags are not touched: a sensor
    delay candidate, or a slower dynamic (:func:`channel_lags`). Returns the shifted copy
    and the latencies removed [s] (> 0: the channel lagged)."""
    shifts = np.arange(-LATENCY_MAX_SAMPLES, LATENCY_MAX_SAMPLES + 1e-9, 0.05)
    zero = int(np.argmin(np.abs(shifts)))
    cost = np.array([np.mean((fractional_advance(rig, h)[keep] - sim[keep]) ** 2, axis=0) for h in shifts])
    cost = cost - noise[None, :] ** 2
    best = np.argmin(cost, axis=0)
    columns = np.arange(rig.shape[1])
    # a minimum on the search's end is a larger lag (a delay candidate), not a latency
    inside = (best > 0) & (best < shifts.size - 1)
    use = inside & (np.abs(shifts[best]) >= LATENCY_MIN_SAMPLES) & (cost[zero] > 0) & \
        (cost[best, columns] <= LATENCY_GAIN * cost[zero])
    if not use.any():
        return rig.copy(), {}
    shifted = fractional_advance(rig, np.where(use, shifts[best], 0.0))
    out = np.where(use[None, :], shifted, rig)
    return out, {signals[j]: float(shifts[best[j]] * dt) for j in np.flatnonzero(use)}


@dataclass
class Split:
    """Windows over the aligned samples and their split into training and held-out blocks."""

    window: np.ndarray            # (N,) window index of each aligned sample, -1 = warm-up
    n_windows: int
    train: np.ndarray             # window indices
    held_out: np.ndarray
    window_s: float
    block_s: float
    window_start_s: np.ndarray    # (n_windows,)


def split(time: np.ndarray, block_s: float, window_s: float, warmup_s: float,
          fit_horizon_s: float | None = None) -> Split:
    """Blocks of ``block_s`` alternate: even blocks train, odd blocks are held out
    (the generator's even blocks are step sequences, odd ones smooth multisines:
    different excitation). Each block is cut into windows of ``window_s`` (the unit
    of the bootstrap). ``fit_horizon_s``: only the training windows that start before
    it train (the fits' searches then replay up to there only, :class:`.candidates.Evaluator`);
    the held-out windows are all of them; None: no horizon."""
    per_block = max(1, int(round(block_s / window_s)))
    window = np.floor(time / window_s).astype(int)
    window[time < warmup_s] = -1
    n_windows = int(window.max()) + 1
    counts = np.bincount(window[window >= 0], minlength=n_windows)
    full = np.flatnonzero(counts >= 0.5 * window_s / max(np.median(np.diff(time)), 1e-12))
    block = full // per_block
    train, held = full[block % 2 == 0], full[block % 2 == 1]
    if fit_horizon_s is not None:
        train = train[train * window_s < fit_horizon_s]
        if train.size == 0 and held.size > 0:
            raise DiagnosisError(f"a fit horizon of {fit_horizon_s:g} s leaves no training window (the first starts "
                                 f"at {full[block % 2 == 0][0] * window_s:g} s, after the {warmup_s:g} s warm-up): "
                                 f"give a longer one, or 0 for every training block")
    if train.size == 0 or held.size == 0:
        raise DiagnosisError(f"{time[-1] - time[0]:.1f} s of recording is too short to tell candidates apart: "
                             f"need at least {warmup_s + 2 * block_s:.1f} s (a training and a held-out block "
                             f"of {block_s:g} s)")
    return Split(window=window, n_windows=n_windows, train=train, held_out=held, window_s=window_s,
                 block_s=block_s, window_start_s=np.arange(n_windows) * window_s)


def tolerant_square(rig: np.ndarray, sim: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Squared normalised residual, each sample the smallest of rig - sim at the same
    sample and one sample earlier or later (see :meth:`Scorer.window_sse`)."""
    d2 = ((rig - sim) / scale) ** 2
    d2[1:] = np.minimum(d2[1:], ((rig[1:] - sim[:-1]) / scale) ** 2)
    d2[:-1] = np.minimum(d2[:-1], ((rig[:-1] - sim[1:]) / scale) ** 2)
    return d2


@nb.njit(parallel=True, cache=True)
def batch_window_sse(out, columns, low, high, sim_start, rig, scale, window, n_windows):
    """Per-window sums of :func:`tolerant_square` for a whole batch of raw solver outputs
    ``out`` (B, T, width): selects the measured columns, saturates them at the
    transducer range [low, high] and compares with ``rig`` (N, S) starting at sim row
    ``sim_start``; in parallel over the batch, without temporaries."""
    n_batch, n, n_sig = out.shape[0], rig.shape[0], rig.shape[1]
    result = np.zeros((n_batch, n_windows, n_sig))
    for b in nb.prange(n_batch):
        for i in range(n):
            w = window[i]
            if w < 0:
                continue
            for s in range(n_sig):
                best = np.inf
                for shift in (-1, 0, 1):
                    j = i + shift
                    if j < 0 or j >= n:
                        continue
                    v = min(max(out[b, sim_start + j, columns[s]], low[s]), high[s])
                    r = (rig[i, s] - v) / scale[s]
                    if r * r < best:
                        best = r * r
                result[b, w, s] += best
    return result


@dataclass
class Scorer:
    """Turns a simulated run into per-window sums of squared normalised residuals."""

    rig: np.ndarray               # (N, n_signals) aligned recorded values
    scale: np.ndarray             # (n_signals,) ranges
    noise: np.ndarray             # (n_signals,) noise std, SI
    split: Split
    sim_slice: slice

    def window_sse(self, sim: np.ndarray) -> np.ndarray:
        """(n_windows, n_signals) sums of squared normalised residuals of one run (T-1, n_signals).

        Each sample's residual is the smallest of rig - sim at the same sample and at
        one sample earlier or later: a sharp event (a rod reaching its stop, a chamber
        draining) that the sim places within one sample of the rig is within the
        sampling resolution, not a gap (a 12 MPa drop over 3 samples shifted by a
        fraction of a sample otherwise counts as MPa of residual)."""
        return self._window_sse_against(self.rig, sim[self.sim_slice])

    @cached_property
    def counts(self) -> np.ndarray:
        """(n_windows,) samples per window (read on every loss: computed once)."""
        w = self.split.window
        return np.bincount(w[w >= 0], minlength=self.split.n_windows).astype(float)

    floor: np.ndarray | None = None   # (draws, n_windows, n_signals) sse of perfect-model fakes (set_floor)
    noise_rel_error: np.ndarray | None = None   # (n_signals,) relative std of the noise variance estimate

    def set_floor(self, replays: np.ndarray, limits: np.ndarray, sim: np.ndarray, rng: np.random.Generator) -> None:
        """The residual a perfect model would leave, window by window: fake rigs made
        of ``replays`` (K, T-1, n_signals: the nominal sim from initial states drawn
        within the estimate's uncertainty) plus white noise, saturated at the
        transducer ``limits`` (n_signals, 2), scored against the nominal ``sim``
        exactly as the rig is (:meth:`window_sse`).

        Why not ``MSE - sigma^2``: (1) the one-sample tolerance of :meth:`window_sse`
        takes the smallest of three squared residuals, so pure noise scores 0.6 to
        0.98 sigma^2 depending on the signal's slope (measured on the reference bench):
        subtracting sigma^2 hid real gaps up to that much; (2) a trapped oil volume
        (directional valve closed, rod on its stop, no leakage) keeps whatever
        pressure it was closed at: identification scenario 12, effect-free, froze
        chamber A up to 0.6 bar away for a 0.01 bar change of the initial pump
        pressure, and 3.7 bar away from the y0 estimate of one noise draw, for a
        second: not a model gap. The noise level of the
        fakes is calibrated once so that the spectral estimate (:func:`noise_std`)
        reads the same from a fake as from the rig."""
        sim_slice = self.sim_slice
        base = sim[sim_slice]
        draws = [rng.standard_normal(self.rig.shape) for _ in range(replays.shape[0])]
        first = np.clip(replays[0][sim_slice] + draws[0] * self.noise, limits[:, 0], limits[:, 1])
        read = noise_std(first - base, 1.0)   # the same estimator (sigma does not depend on its dt)
        sigma = self.noise * np.clip(self.noise / np.maximum(read, 1e-300), 0.5, 2.0)
        fakes = [np.clip(replay[sim_slice] + draw * sigma, limits[:, 0], limits[:, 1])
                 for replay, draw in zip(replays, draws)]
        self.floor = np.array([self._window_sse_against(fake, base) for fake in fakes])
        # the noise level itself is an estimate: its relative error (read from the fakes,
        # whose noise is known) moves the floor with it
        reads = np.array([noise_std(fake - replay[sim_slice], 1.0) for fake, replay in zip(fakes, replays)])
        self.noise_rel_error = np.std((reads / np.maximum(sigma, 1e-300)) ** 2, axis=0, ddof=1) \
            if len(fakes) > 1 else np.zeros(self.rig.shape[1])

    def _window_sse_against(self, rig: np.ndarray, sim_aligned: np.ndarray) -> np.ndarray:
        d2 = tolerant_square(rig, sim_aligned, self.scale)
        keep = self.split.window >= 0
        w = self.split.window[keep]
        return np.column_stack([np.bincount(w, weights=d2[keep, j], minlength=self.split.n_windows)
                                for j in range(d2.shape[1])])

    def floor_mse(self, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(floor, spread) of the normalised MSE over ``windows``, per signal: the mean of
        the perfect-model fakes' MSE and the standard deviation a single rig's MSE has
        around it (their spread, at least the white-noise ``floor sqrt(2/n)``; times
        ``sqrt(1 + 1/K)`` for the floor's own sampling error), combined with the floor's
        error from that of the noise level it is built on (``noise_rel_error``). Without
        :meth:`set_floor`: the white-noise floor ``(sigma / range)^2``."""
        n = self.counts[windows].sum()
        if self.floor is None:
            fl = (self.noise / self.scale) ** 2
            return fl, fl * np.sqrt(2.0 / n)
        draws = self.capped(self.floor, windows).sum(axis=1) / n     # (K, n_signals)
        k = draws.shape[0]
        fl = draws.mean(axis=0)
        # the spread of what a perfect model scores: white noise alone gives fl sqrt(2/n);
        # a replay that is sensitive to its initial state (a trapped volume) spreads more
        spread = np.maximum(draws.std(axis=0, ddof=1) if k > 1 else 0.0, fl * np.sqrt(2.0 / n))
        # and the noise level the floor was built on is known only to noise_rel_error
        return fl, np.hypot(spread * np.sqrt(1.0 + 1.0 / k), fl * self.noise_rel_error)

    @cached_property
    def fit_rows(self) -> int:
        """Aligned samples a training loss reads: up to the one after the last training sample
        (:func:`tolerant_square`'s one-sample tolerance)."""
        last = int(np.flatnonzero(np.isin(self.split.window, self.split.train))[-1])
        return min(self.rig.shape[0], last + 2)

    @cached_property
    def beyond_fit(self) -> np.ndarray:
        """Windows not wholly inside :attr:`fit_rows` (NaN in a partial run)."""
        inside = np.bincount(self.split.window[:self.fit_rows][self.split.window[:self.fit_rows] >= 0],
                             minlength=self.split.n_windows)
        return np.flatnonzero(inside < self.counts)

    def gaps(self, sse: np.ndarray, windows: np.ndarray) -> np.ndarray:
        """Per-signal gap (fraction of range, beyond the floor) over ``windows``.
        ``sse``: (n_windows, n_signals) or (B, n_windows, n_signals).

        Raises:
            ValueError: ``sse`` is a partial run's (NaN in ``windows``): a search's result
                must be replayed whole (:meth:`.candidates.Evaluator.complete`) first."""
        if np.isnan(sse[..., windows, :]).any():
            raise ValueError("Scorer.gaps: windows of a partial replay (the fit horizon's) read as held out")
        counts = self.counts[windows]
        mse = self.capped(sse, windows).sum(axis=-2) / counts.sum()
        fl, se = self.floor_mse(windows)
        return np.sqrt(np.maximum(mse - fl - FLOOR_Z * se, 0.0))

    @staticmethod
    def total(gaps: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean(gaps ** 2, axis=-1))

    def train_loss(self, sse: np.ndarray) -> np.ndarray:
        return self.capped(sse, self.split.train).sum(axis=(-2, -1))

    def capped(self, sse: np.ndarray, windows: np.ndarray) -> np.ndarray:
        """``sse[..., windows, :]`` with each window's MSE capped at WINDOW_CAP x the median window's (per signal)."""
        part = sse[..., windows, :]
        counts = self.counts[windows][:, None]
        m = part / counts
        return np.minimum(m, WINDOW_CAP * np.median(m, axis=-2, keepdims=True)) * counts

    def window_weights(self, sse: np.ndarray, windows: np.ndarray) -> np.ndarray:
        """(len(windows), n_signals) factors on a residual that make its squares sum to :meth:`capped`."""
        raw = sse[..., windows, :]
        return np.sqrt(self.capped(sse, windows) / np.maximum(raw, 1e-300))


def check_units(prepared: Prepared, sim: np.ndarray, ranges: np.ndarray) -> None:
    """A recorded signal whose span differs from the sim's by a factor typical of a
    unit mix-up (bar vs Pa, deg vs rad, l/min vs m^3/s ...) is an error, not a gap.

    Raises:
        DiagnosisError: names the signal, the ratio and the likely unit.
    """
    known = {1e-5: "bar instead of Pa", 1e-6: "MPa instead of Pa", 180 / np.pi: "degrees instead of rad",
             6e4: "l/min instead of m^3/s", 1e3: "mm or milli-units instead of SI", 30 / np.pi: "rpm instead of rad/s"}
    for j, name in enumerate(prepared.signals):
        rig = np.percentile(np.abs(prepared.measured[:, j]), 99)
        model = np.percentile(np.abs(sim[:, j]), 99)
        if rig <= 0 or model <= 0:
            continue
        if model < 0.01 * (ranges[j, 1] - ranges[j, 0]):
            # the sim keeps it within 1 % of its transducer range of zero (a blocked cylinder's
            # chambers): the rig's reading there is noise and offset, not a unit to judge
            continue
        ratio = rig / model
        if ratio < 0.05 or ratio > 20:
            guess = min(known, key=lambda r: abs(np.log(ratio / r)))
            hint = f" ({known[guess]}?)" if abs(np.log(ratio / guess)) < 0.7 else ""
            raise DiagnosisError(f"{prepared.source}: {name} is {ratio:.3g} times what the sim predicts for the "
                                 f"recorded commands{hint}; the recording must be in SI units "
                                 f"(the plant's signal table)")
