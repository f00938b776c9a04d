"""Periodic effects judged in the frequency domain: a line at a fixed order of a shaft's
rotation (``drive_speed_ripple``: the shaft speed times ``1 + a sin(k theta)``).

Such an effect cannot be judged on the time-domain residual. The sim's shaft angle is the
integral of its own speed, and a real drive runs a fraction of a per cent off the sim's
speed (another time constant, drift on the speed sensor). Over a 24 s recording at 150
rad/s and order 9, 0.1 % of speed is 32 rad of phase: the sim's ripple is in phase with the
rig's in some stretches and against it in others. On the variant rig, a hidden ripple at
1.25x the bench file's size was fitted at 1.20x, yet removed nothing the recalibration had
not (its held-out gap 0.84 of the recalibration's). On no-effect cases the ripple soaked up
coloured noise and drift just as well (0.85 and 0.86), and it was the partner in 16 of the
19 best pairs.

The line itself does not care about phase. Each short window (:data:`WINDOW_S`) of a
recorded channel has a Hann-windowed DFT at the line's frequency ``k w / (2 pi)``, where w is
the window's mean recorded shaft speed. Its power, summed over the windows, is compared with
the power at :data:`REFERENCE_OFFSETS` beside it, the local background of noise and plant
dynamics. Without the effect, the ratio is 1 give or take the spread of a mean of about a
hundred chi-square(2) draws (about 0.15). A line is "present" at :data:`PRESENT_RATIO` or more
on the effect's own speed channel. The size is the square root of the rig's line power above
its background over the sim's at the bench file's size, the same windows read on a replay with
the effect at scale 1.
"""
from __future__ import annotations

import numpy as np

WINDOW_S = 0.256              # DFT window [s] (at 1 kHz: 256 samples, a 3.9 Hz bin)
HOP = 0.5                     # window hop, as a fraction of its length
MAX_SPEED_SPREAD = 0.04       # a window counts where its quarters' mean shaft speeds span less than this share
MIN_CYCLES = 8                # ... the line has this many periods in it
MAX_FREQUENCY = 0.4           # ... and lies below this share of the sample rate (the reference bins too)
REFERENCE_OFFSETS = (-0.24, -0.18, -0.12, 0.12, 0.18, 0.24)   # background bins, x the line's frequency
PRESENT_RATIO = 4.0           # line power / background power at which the line is present
MIN_WINDOWS = 20              # fewer usable windows: the line is not judged
SPECTRUM_ORDERS = (0.7, 1.3, 0.01)   # the report's order spectrum: from, to, step (x the line's order)


def windows(speed: np.ndarray, keep: np.ndarray, order: float, dt: float) -> list[tuple[int, float]]:
    """The usable windows: (first sample, line frequency [Hz]) of each window of
    ``WINDOW_S`` inside ``keep`` (past the warm-up) where the shaft ``speed`` [rad/s] is
    steady enough for the line at ``order`` per revolution to stay in its bin."""
    n = max(16, int(round(WINDOW_S / dt)))
    hop = max(1, int(n * HOP))
    top = MAX_FREQUENCY / dt / (1.0 + max(REFERENCE_OFFSETS))
    out = []
    for start in range(0, speed.size - n + 1, hop):
        if not keep[start:start + n].all():
            continue
        quarters = speed[start:start + n - n % 4].reshape(4, -1).mean(axis=1)   # (the ripple averages out)
        mean = float(np.mean(quarters))
        if mean <= 0.0 or np.ptp(quarters) > MAX_SPEED_SPREAD * mean:
            continue
        f = order * mean / (2.0 * np.pi)
        if f * n * dt < MIN_CYCLES or f > top:
            continue
        out.append((start, f))
    return out


def line_power(x: np.ndarray, wins: list[tuple[int, float]], dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(line, background): each column of ``x`` (T, n)'s Hann-windowed DFT power at the
    line's frequency, and the mean of it at the reference bins, summed over ``wins``."""
    power = powers(x, wins, dt, 1.0 + np.array((0.0,) + REFERENCE_OFFSETS))
    return power[0], power[1:].mean(axis=0)


def powers(x: np.ndarray, wins: list[tuple[int, float]], dt: float, factors: np.ndarray) -> np.ndarray:
    """(factors, n): each column of ``x`` (T, n)'s Hann-windowed DFT power at ``factors`` x
    each window's line frequency, summed over ``wins`` (each window's mean and trend out)."""
    n = max(16, int(round(WINDOW_S / dt)))
    t = np.arange(n) * dt
    hann = np.hanning(n)
    ramp = np.vstack([np.ones(n), t - t.mean()]).T
    total = np.zeros((len(factors), x.shape[1]))
    for start, f in wins:
        seg = x[start:start + n]
        seg = seg - ramp @ np.linalg.lstsq(ramp, seg, rcond=None)[0]
        basis = np.exp(-2j * np.pi * np.outer(f * np.asarray(factors), t)) * hann   # (factors, n)
        total += np.abs(basis @ seg) ** 2
    return total


def judge(rig: np.ndarray, replay_off: np.ndarray, replay_on: np.ndarray, speed: np.ndarray, keep: np.ndarray,
          order: float, dt: float, signals: tuple[str, ...], speed_signal: str) -> dict:
    """The line of one periodic effect in a recording. ``rig`` (T, n) the recorded channels;
    ``replay_off`` / ``replay_on`` the sim's replay without the effect and with it at the
    bench file's size (scale 1), on the same samples; ``speed`` the recorded shaft speed
    [rad/s]. Returns the windows used, per channel the rig's line / background ratio and the
    size the rig's line gives (None where the sim at scale 1 shows no line there), and the
    verdict read on ``speed_signal``: ``present`` and its ``scale``."""
    wins = windows(speed, keep, order, dt)
    out = {"order": float(order), "windows": len(wins), "speed_signal": speed_signal, "present": False,
           "scale": None, "ratio": None, "per_channel": {}}
    if len(wins) < MIN_WINDOWS:
        out["text"] = (f"{len(wins)} windows with a steady shaft speed ({MIN_WINDOWS} needed): "
                       f"the line at {order:g}x shaft speed is not judged")
        return out
    line, back = line_power(rig, wins, dt)
    own_column = signals.index(speed_signal) if speed_signal in signals else None
    if own_column is not None:   # (for the report's plot: the speed channel's power by order around the line)
        orders = np.round(np.arange(SPECTRUM_ORDERS[0], SPECTRUM_ORDERS[1] + 1e-9, SPECTRUM_ORDERS[2]) * order, 6)
        power = powers(rig[:, own_column:own_column + 1], wins, dt, orders / order)[:, 0]
        out["order_spectrum"] = {"order": orders.tolist(), "power_to_background": (power / back[own_column]).tolist()}
    model_line, model_back = line_power(replay_on - replay_off, wins, dt)
    for j, name in enumerate(signals):
        ratio = float(line[j] / back[j]) if back[j] > 0 else float("inf")
        visible = model_line[j] > back[j]               # the sim at scale 1 would show a line there
        scale = float(np.sqrt(max(line[j] - back[j], 0.0) / model_line[j])) if visible else None
        out["per_channel"][name] = {"ratio": ratio, "scale": scale, "visible_at_scale_1": bool(visible)}
    own = out["per_channel"].get(speed_signal)
    if own is None:
        out["text"] = f"{speed_signal} not recorded: the line at {order:g}x shaft speed is not judged"
        return out
    out["ratio"] = own["ratio"]
    out["present"] = own["ratio"] >= PRESENT_RATIO and own["scale"] is not None
    out["scale"] = own["scale"]
    out["text"] = (f"a line at {order:g}x shaft speed in {speed_signal}, {own['ratio']:.1f}x the background beside "
                   f"it over {len(wins)} windows of {1e3 * WINDOW_S:.0f} ms"
                   + (f" (size {own['scale']:.2f}x the bench file's)" if own["scale"] is not None else "")
                   if out["present"] else
                   f"no line at {order:g}x shaft speed in {speed_signal} ({own['ratio']:.2f}x the background beside "
                   f"it over {len(wins)} windows; {PRESENT_RATIO:g}x needed)")
    return out
