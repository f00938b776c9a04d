"""WHERE: locate the residual between the rig and the nominal sim, per signal,
per operating regime, per frequency band and per time window.

All figures are noise-corrected (see :mod:`.metrics`): what is left after the
sensor-noise floor is the gap the model has to explain.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import signal as sps

from hydraulics_sim.diagnosis.metrics import tolerant_square

BANDS_HZ = ((0.0, 1.0), (1.0, 10.0), (10.0, 50.0), (50.0, 200.0), (200.0, 500.0))
SMOOTH_S = 0.02          # moving average for derivatives of noisy signals
MIN_FRACTION = 0.02      # regime bins with fewer samples are not reported


def smooth(x: np.ndarray, n: int) -> np.ndarray:
    """Moving average over ``n`` samples (edges held)."""
    if n <= 1:
        return x
    kernel = np.ones(n) / n
    return np.convolve(np.pad(x, (n // 2, n - 1 - n // 2), mode="edge"), kernel, mode="valid")


def locate(signals: tuple[str, ...], rig: np.ndarray, sim: np.ndarray, inputs: np.ndarray, scale: np.ndarray,
           noise: np.ndarray, dt: float, keep: np.ndarray, regimes: Callable[..., dict[str, np.ndarray]],
           input_names: tuple[str, ...], units: dict[str, str], window_s: float = 0.5, top_windows: int = 5,
           pressure_signal: str | None = None) -> dict:
    """The WHERE answer for aligned ``rig`` and ``sim`` (N, n_signals) and the commands
    ``inputs`` (N, len(input_names)) that produced them; ``keep`` masks out the warm-up.
    ``regimes(rig_by_signal, inputs, dt)``: the plant's operating-regime labels
    (:meth:`hydraulics_sim.diagnosis.model.DiagnosisModel.regimes`); ``units``: per signal."""
    rig, sim, inputs = rig[keep], sim[keep], inputs[keep]
    resid = (rig - sim) / scale
    noise_n = noise / scale
    mse = np.mean(resid ** 2, axis=0)
    # the gap as the scores count it: events within one sample are not a gap (metrics.tolerant_square)
    gap = np.sqrt(np.maximum(np.mean(tolerant_square(rig, sim, scale), axis=0) - noise_n ** 2, 0.0))
    per_signal = sorted(({"signal": s, "unit": units.get(s, ""), "nrmse_pct": 100 * float(np.sqrt(mse[j])),
                          "gap_pct": 100 * float(gap[j]), "noise_pct": 100 * float(noise_n[j]),
                          "rmse": float(np.sqrt(mse[j]) * scale[j]), "range": float(scale[j])}
                         for j, s in enumerate(signals)), key=lambda d: -d["gap_pct"])
    excess = np.mean(resid ** 2 - noise_n ** 2, axis=1)   # per sample, mean over signals
    total = float(excess.mean())
    # a residual within the noise on average has no gap to place in a regime (its
    # density against a mean excess of about 0 would be any number)
    labels = regimes({s: rig[:, j] for j, s in enumerate(signals)}, inputs, dt) if total > 0.0 else {}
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
                    best_input, best_c = input_names[j], c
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
    # (no window ranking for a residual within the noise on average: its share of a mean
    # excess of about 0 would be any number, as for the regimes above)
    order = np.argsort(per_window)[::-1][:top_windows] if total > 0.0 else []
    window_rows = []
    for i in order:
        sl = slice(i * n_w, (i + 1) * n_w)
        g = np.mean(resid[sl] ** 2, axis=0) - noise_n ** 2
        row = {"start_index": int(times[i]), "share": float(per_window[i] / (total * excess.size)),
               "worst_signal": signals[int(np.argmax(g))]}
        if pressure_signal in signals:   # the plant's main pressure (DiagnosisModel.pressure_signal)
            row["pressure_bar"] = float(np.mean(rig[sl, signals.index(pressure_signal)]) / 1e5)
        window_rows.append(row)
    return {"per_signal": per_signal, "regimes": regime_rows, "bands": band_rows, "windows": window_rows,
            "spectrum": {"f_hz": f, "excess_psd": excess_psd, "psd": psd, "floor": floor}}
