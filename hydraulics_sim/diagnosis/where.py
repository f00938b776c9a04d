"""WHERE: locate the residual between the rig and the nominal sim, per signal,
per operating regime, per frequency band and per time window.

All figures are noise-corrected (see :mod:`.metrics`): what is left after the
sensor-noise floor is the gap the model has to explain.
"""
from __future__ import annotations

import numpy as np
from scipy import signal as sps

from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.diagnosis.metrics import tolerant_square
from hydraulics_sim.plants.ep_bench.layout import INPUTS

BANDS_HZ = ((0.0, 1.0), (1.0, 10.0), (10.0, 50.0), (50.0, 200.0), (200.0, 500.0))
SMOOTH_S = 0.02          # moving average for derivatives of noisy signals
MIN_FRACTION = 0.02      # regime bins with fewer samples are not reported


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    kernel = np.ones(n) / n
    return np.convolve(np.pad(x, (n // 2, n - 1 - n // 2), mode="edge"), kernel, mode="valid")


def regimes(rig: dict[str, np.ndarray], inputs: np.ndarray, dt: float, swash_max: float,
            swash_min: float) -> dict[str, np.ndarray]:
    """Operating-regime label arrays (strings) per variable, from the recorded signals."""
    n = int(round(SMOOTH_S / dt))
    out: dict[str, np.ndarray] = {}
    p_bar = _smooth(rig["pump_pressure"], n) / 1e5
    out["pump pressure"] = np.array(["< 50 bar", "50-100 bar", "100-200 bar", ">= 200 bar"], dtype=object)[
        np.digitize(p_bar, [50, 100, 200])]
    phi = _smooth(rig["swash_angle"], n)
    ratio = np.tan(np.clip(phi, 0, None)) / np.tan(swash_max)
    out["displacement"] = np.array(["< 25 %", "25-50 %", "50-75 %", ">= 75 %"], dtype=object)[
        np.digitize(ratio, [0.25, 0.5, 0.75])]
    rate = np.gradient(phi, dt)
    out["swash plate motion"] = np.where(rate > 0.2, "stroking", np.where(rate < -0.2, "destroking", "steady")).astype(object)
    span = swash_max - swash_min
    out["limit stops"] = np.where(phi > swash_max - 0.02 * span, "at max stop",
                                  np.where(phi < swash_min + 0.02 * span, "at min stop", "between stops")).astype(object)
    dp = np.gradient(p_bar, dt)
    out["dynamics"] = np.where((np.abs(dp) > 50.0) | (np.abs(rate) > 0.2), "transient", "steady state").astype(object)
    if "drive_speed" in rig:
        rpm = _smooth(rig["drive_speed"], n) * 30 / np.pi
        out["drive speed"] = np.array(["< 1300 rpm", "1300-1600 rpm", ">= 1600 rpm"], dtype=object)[
            np.digitize(rpm, [1300, 1600])]
    if "cylinder_position" in rig:
        v = np.gradient(_smooth(rig["cylinder_position"], 5 * n), dt)
        out["cylinder motion"] = np.where(v > 0.005, "extending", np.where(v < -0.005, "retracting", "still")).astype(object)
    out["directional valve"] = np.where(inputs[:, INPUTS.index("directional_valve")] > 0.05, "open to extend",
                                        np.where(inputs[:, INPUTS.index("directional_valve")] < -0.05,
                                                 "open to retract", "closed")).astype(object)
    return out


def locate(signals: tuple[str, ...], rig: np.ndarray, sim: np.ndarray, inputs: np.ndarray, scale: np.ndarray,
           noise: np.ndarray, dt: float, keep: np.ndarray, swash_max: float, swash_min: float,
           window_s: float = 0.5, top_windows: int = 5) -> dict:
    """The WHERE answer for aligned ``rig`` and ``sim`` (N, n_signals) and the commands
    ``inputs`` (N, 5) that produced them; ``keep`` masks out the warm-up."""
    table = load_signal_table()
    rig, sim, inputs = rig[keep], sim[keep], inputs[keep]
    resid = (rig - sim) / scale
    noise_n = noise / scale
    mse = np.mean(resid ** 2, axis=0)
    # the gap as the scores count it: events within one sample are not a gap (metrics.tolerant_square)
    gap = np.sqrt(np.maximum(np.mean(tolerant_square(rig, sim, scale), axis=0) - noise_n ** 2, 0.0))
    per_signal = sorted(({"signal": s, "unit": table.by_name(s).unit, "nrmse_pct": 100 * float(np.sqrt(mse[j])),
                          "gap_pct": 100 * float(gap[j]), "noise_pct": 100 * float(noise_n[j]),
                          "rmse": float(np.sqrt(mse[j]) * scale[j]), "range": float(scale[j])}
                         for j, s in enumerate(signals)), key=lambda d: -d["gap_pct"])
    excess = np.mean(resid ** 2 - noise_n ** 2, axis=1)   # per sample, mean over signals
    total = max(float(excess.mean()), 1e-300)
    labels = regimes({s: rig[:, j] for j, s in enumerate(signals)}, inputs, dt, swash_max, swash_min)
    regime_rows = []
    for variable, lab in labels.items():
        for value in dict.fromkeys(lab):
            mask = lab == value
            fraction = float(mask.mean())
            if fraction < MIN_FRACTION:
                continue
            sub = resid[mask]
            g = np.sqrt(np.maximum(np.mean(sub ** 2, axis=0) - noise_n ** 2, 0.0))
            j = int(np.argmax(g))
            regime_rows.append({"variable": variable, "regime": str(value), "fraction": fraction,
                                "density": float(excess[mask].mean() / total),
                                "share": float(excess[mask].sum() / (total * excess.size)),
                                "worst_signal": signals[j], "worst_gap_pct": 100 * float(g[j])})
    regime_rows.sort(key=lambda r: -r["density"])
    # frequency bands: excess PSD over the white floor, and coherence with each command
    fs = 1.0 / dt
    nper = min(1024, resid.shape[0])
    f, psd = sps.welch(resid, fs=fs, nperseg=nper, axis=0)
    floor = 2.0 * noise_n ** 2 * dt
    excess_psd = np.maximum(psd - floor, 0.0)
    df = f[1] - f[0]
    varying = [j for j in range(inputs.shape[1]) if np.std(inputs[:, j]) > 1e-9]
    coh = {}
    for j in varying:
        for s in range(resid.shape[1]):
            _, c = sps.coherence(inputs[:, j], resid[:, s], fs=fs, nperseg=nper)
            coh[(j, s)] = c
    band_rows = []
    total_excess = max(float(excess_psd.sum() * df), 1e-300)
    for s, name in enumerate(signals):
        for lo, hi in BANDS_HZ:
            m = (f >= lo) & (f < hi) if hi < fs / 2 else (f >= lo)
            energy = float(excess_psd[m, s].sum() * df)
            best_input, best_c = "", 0.0
            for j in varying:
                c = float(np.mean(coh[(j, s)][m])) if m.any() else 0.0
                if c > best_c:
                    best_input, best_c = INPUTS[j], c
            peak = float(f[m][np.argmax(excess_psd[m, s])]) if m.any() and energy > 0 else float("nan")
            band_rows.append({"signal": name, "band_hz": [lo, hi], "share": energy / total_excess,
                              "gap_pct": 100 * float(np.sqrt(energy)), "peak_hz": peak,
                              "coherent_input": best_input, "coherence": best_c})
    band_rows.sort(key=lambda r: -r["share"])
    # time windows that contribute most
    n_w = max(1, int(round(window_s / dt)))
    k = excess.size // n_w
    per_window = excess[:k * n_w].reshape(k, n_w).sum(axis=1)
    times = np.flatnonzero(keep)[:k * n_w:n_w]
    order = np.argsort(per_window)[::-1][:top_windows]
    window_rows = []
    for i in order:
        sl = slice(i * n_w, (i + 1) * n_w)
        g = np.mean(resid[sl] ** 2, axis=0) - noise_n ** 2
        window_rows.append({"start_index": int(times[i]), "share": float(per_window[i] / (total * excess.size)),
                            "worst_signal": signals[int(np.argmax(g))],
                            "pump_pressure_bar": float(np.mean(rig[sl, signals.index("pump_pressure")]) / 1e5)})
    return {"per_signal": per_signal, "regimes": regime_rows, "bands": band_rows, "windows": window_rows,
            "spectrum": {"f_hz": f, "excess_psd": excess_psd, "psd": psd, "floor": floor}}
