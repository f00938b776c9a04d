"""The diagnosis as an HTML report (plots embedded, one file) and a JSON summary.

Plots: rig vs sim before and after over the held-out block with the largest
gap, per-signal gap before/after, the residual map over the plant's pressure x
displacement, residual spectra against the noise floor; tables: ranking with
held-out figures and bootstrap ranges, forward selection, regimes, bands and
time windows.
"""
from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import numpy as np

from hydraulics_hil.signals import load_signal_table
from hydraulics_sim.diagnosis.periodic import PRESENT_RATIO

DISPLAY = {"Pa": (1e-5, "bar"), "m^3/s": (6e4, "l/min"), "rad": (180 / np.pi, "deg"), "m": (1e3, "mm")}


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return f'<img src="data:image/png;base64,{base64.b64encode(buf.getvalue()).decode()}">'


def _fmt(x, digits=4) -> str:
    if isinstance(x, (float, np.floating)):
        return f"{x:.{digits}g}"
    return html.escape(str(x))


def _table(rows: list[dict], columns: list[tuple[str, str]]) -> str:
    head = "".join(f"<th>{html.escape(title)}</th>" for _k, title in columns)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(k, ''))}</td>" for k, _t in columns) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _overlay(d, names: list[str]) -> str:
    import matplotlib.pyplot as plt
    tr = d.traces
    t, held = tr["time"], tr["held_out_mask"]
    # the held-out half second with the largest nominal gap, and a little before it
    slot = np.floor(t / 0.5).astype(int)
    resid = np.mean(((tr["rig"] - tr["nominal"]) / tr["scale"]) ** 2, axis=1)
    scores = {b: resid[(slot == b) & held].mean() for b in np.unique(slot[held & (t >= d.split["warmup_s"])])}
    b = max(scores, key=scores.get)
    m = (t >= 0.5 * b - 0.1) & (t < 0.5 * b + 0.5)
    table = tr.get("table") or load_signal_table()   # the plant's own signal table (units)
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 2.2 * len(names)), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        j = d.signals.index(name)
        factor, unit = DISPLAY.get(table.by_name(name).unit, (1.0, table.by_name(name).unit))
        ax.plot(t[m], tr["rig"][m, j] * factor, color="k", lw=0.8, label="rig")
        ax.plot(t[m], tr["nominal"][m, j] * factor, color="tab:red", lw=1.0, label="sim as configured")
        if "after" in tr:
            ax.plot(t[m], tr["after"][m, j] * factor, color="tab:blue", lw=1.0, ls="--",
                    label="sim + " + " + ".join(d.how_far.get("added", [])))
        ax.set_ylabel(f"{name}\n[{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[0, 0].set_title(f"held-out data, {t[m][0]:.2f}-{t[m][-1]:.2f} s: the half second with the largest gap",
                         fontsize=9)
    axes[-1, 0].set_xlabel("time [s]")
    return _png(fig)


def _gap_bars(d) -> str:
    import matplotlib.pyplot as plt
    hf = d.how_far
    names = list(hf["before_per_signal_pct"])
    before = [hf["before_per_signal_pct"][n] for n in names]
    fig, ax = plt.subplots(figsize=(10, 3))
    x = np.arange(len(names))
    ax.bar(x - 0.2, before, 0.4, color="tab:red", label="sim as configured")
    if "after_per_signal_pct" in hf:
        ax.bar(x + 0.2, [hf["after_per_signal_pct"][n] for n in names], 0.4, color="tab:blue",
               label="with " + " + ".join(hf["added"]))
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("held-out gap [% of range]\n(beyond sensor noise)", fontsize=8)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return _png(fig)


def _regime_map(d) -> str:
    """The residual density over the plant's main pressure (``traces["pressure_signal"]``:
    :attr:`DiagnosisModel.pressure_signal`) and its second map variable
    (``traces["map_axis"]``: :meth:`DiagnosisModel.map_axis`); none without either."""
    import matplotlib.pyplot as plt
    tr = d.traces
    pressure = tr.get("pressure_signal")
    if tr.get("map_axis") is None or pressure not in d.signals:
        return "<p>(no regime map for this plant or recording)</p>"
    values, label, edges = tr["map_axis"]
    keep = tr["time"] >= d.split["warmup_s"]
    rig = tr["rig"][keep]
    resid = ((rig - tr["nominal"][keep]) / tr["scale"]) ** 2
    noise = np.array([(d.noise[s] / tr["scale"][j]) ** 2 for j, s in enumerate(d.signals)])
    excess = np.mean(resid - noise, axis=1)
    p = rig[:, d.signals.index(pressure)] / 1e5
    x = values[keep]
    pe = np.linspace(0, max(p.max(), 1.0), 9)
    total, _, _ = np.histogram2d(p, x, [pe, edges], weights=excess)
    count, _, _ = np.histogram2d(p, x, [pe, edges])
    density = np.where(count > 50, total / np.maximum(count, 1), np.nan) / max(excess.mean(), 1e-300)
    fig, ax = plt.subplots(figsize=(6, 4))
    im = ax.pcolormesh(edges, pe, density, cmap="magma_r", shading="flat")
    fig.colorbar(im, ax=ax, label="residual density (1 = average)")
    ax.set_xlabel(label)
    ax.set_ylabel(f"{pressure.replace('_', ' ')} [bar]")
    ax.set_title("where the nominal sim departs (noise removed)", fontsize=9)
    return _png(fig)


def _spectra(d, names: list[str]) -> str:
    import matplotlib.pyplot as plt
    sp = d.traces["where_spectrum"]
    f = sp["f_hz"]
    fig, ax = plt.subplots(figsize=(10, 3.5))
    for name in names:
        j = d.signals.index(name)
        line, = ax.loglog(f[1:], sp["psd"][1:, j], lw=0.9, label=name)
        ax.axhline(sp["floor"][j], color=line.get_color(), ls=":", lw=0.8)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("residual PSD [(fraction of range)^2/Hz]", fontsize=8)
    ax.set_title("residual spectra of the nominal sim (dotted: sensor-noise floor)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return _png(fig)


def _order_spectra(d) -> str:
    """The periodic lines judged (stage periodic): the shaft-speed channel's power by
    order around each line, over the background beside it."""
    import matplotlib.pyplot as plt
    lines = {n: line for n, line in d.traces.get("periodic", {}).items() if "order_spectrum" in line}
    if not lines:
        return ""
    fig, axes = plt.subplots(1, len(lines), figsize=(10, 3.2), squeeze=False)
    for ax, (name, line) in zip(axes[0], lines.items()):
        sp = line["order_spectrum"]
        ax.semilogy(sp["order"], sp["power_to_background"], lw=0.9)
        ax.axvline(line["order"], color="k", ls=":", lw=0.8)
        ax.axhline(PRESENT_RATIO, color="r", ls="--", lw=0.8, label=f"present at {PRESENT_RATIO:g}x")
        ax.set_xlabel(f"order [per revolution of the shaft, from {line['speed_signal']}]")
        ax.set_ylabel("power / background beside the line", fontsize=8)
        ax.set_title(f"{name}: {'present' if line['present'] else 'absent'}, {line['ratio']:.1f}x at order "
                     f"{line['order']:g} ({line['windows']} windows)", fontsize=9)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, which="both")
    return "<h2>Which effect: lines at a shaft order (judged by their spectrum)</h2>" + _png(fig)


CSS = """body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em;color:#222}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0}td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}
th{background:#eee}td:first-child{text-align:left}.headline{background:#f4f7fb;border-left:4px solid #36c;padding:0.6em 1em;
white-space:pre-wrap;font-family:monospace;font-size:13px}h2{border-bottom:1px solid #ddd;margin-top:1.5em}"""


def write_report(d, out_dir: Path) -> Path:
    """Write ``report.html`` and ``summary.json`` into ``out_dir``; returns the HTML path."""
    import matplotlib
    matplotlib.use("Agg")
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = d.summary()
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    top = [r["signal"] for r in d.where["per_signal"][:4]]
    ranking_rows = []
    for r in d.ranking:
        row = dict(r)
        row["ci"] = f"{r['reduction_ci_pct'][0]:.0f} to {r['reduction_ci_pct'][1]:.0f}"
        row["p_top_pct"] = 100 * r["p_top"]
        row["fitted"] = "; ".join(
            f"{k} = {v:.3g}" + (f" ({r['parameter_range_5_95'][k][0]:.3g} to {r['parameter_range_5_95'][k][1]:.3g})"
                                if k in r["parameter_range_5_95"] else "")
            for k, v in r["parameters"].items())
        if r.get("shape"):   # the shape it was fitted with (a bound it ends on marked)
            row["fitted"] += "; shape: " + ", ".join(
                f"{k} = {v:.3g}" + (" (on its bound)" if f"{r['candidate']}:{k}" in r.get("at_bound", {}) else "")
                for k, v in r["shape"].items())
        ranking_rows.append(row)
    pairs = [{"effects": " + ".join(p["effects"]), "held_out_gap_pct": p["held_out_gap_pct"],
              "held_out_reduction_pct": p["held_out_reduction_pct"]} for p in d.outcome.get("pairs", [])]
    bands = [dict(b, band=f"{b['band_hz'][0]:g}-{b['band_hz'][1]:g}", share_pct=100 * b["share"])
             for b in d.where["bands"][:10]]
    regimes = [dict(r, fraction_pct=100 * r["fraction"], share_pct=100 * r["share"]) for r in d.where["regimes"][:12]]
    parts = [f"<html><head><meta charset='utf-8'><title>Gap diagnosis: {html.escape(d.source)}</title>"
             f"<style>{CSS}</style></head><body>",
             f"<h1>Sim-to-rig gap diagnosis</h1><p>Recording <b>{html.escape(d.source)}</b> "
             f"({d.duration_s:.1f} s at {1 / d.dt:.0f} Hz), sim configuration <b>{html.escape(d.config)}</b>. "
             f"Held-out figures: blocks of {d.split['block_s']:g} s alternate between training (fit) and held-out "
             f"(score); {d.split['train_windows']} training and {d.split['held_out_windows']} held-out windows of "
             f"{d.split['window_s']:g} s. Gap = RMS residual beyond the sensor-noise floor, in % of the signal's "
             f"recorded range.</p>",
             f"<div class='headline'>{html.escape(d.headline())}</div>",
             "<h2>Rig vs sim, before and after</h2>", _overlay(d, top), _gap_bars(d),
             "<h2>Which effect: ranking on held-out data</h2>",
             _table(ranking_rows, [("rank", "#"), ("candidate", "candidate"), ("enters", "enters the model at"),
                                   ("held_out_gap_pct", "held-out gap %"),
                                   ("held_out_reduction_pct", "reduction %"), ("ci", "reduction 5-95 %"),
                                   ("p_top_pct", "top in % of bootstraps"), ("fitted", "fitted (5-95 % range)")]),
             _order_spectra(d),
             ("<h3>Forward selection: a second effect on top of the first</h3>" +
              _table(pairs, [("effects", "effects"), ("held_out_gap_pct", "held-out gap %"),
                             ("held_out_reduction_pct", "reduction %")])) if pairs else "",
             "<h2>Where: per signal</h2>",
             _table(d.where["per_signal"], [("signal", "signal"), ("unit", "unit"), ("gap_pct", "gap %"),
                                            ("nrmse_pct", "NRMSE % (incl. noise)"), ("noise_pct", "noise %"),
                                            ("rmse", "RMSE [unit]"), ("range", "range [unit]")]),
             "<h2>Where: operating regime</h2>", _regime_map(d),
             _table(regimes, [("variable", "variable"), ("regime", "regime"), ("fraction_pct", "% of time"),
                              ("density", "residual density"), ("share_pct", "% of residual"),
                              ("worst_signal", "worst signal"), ("worst_gap_pct", "its gap %")]),
             "<h2>Where: frequency</h2>", _spectra(d, top[:3]),
             _table(bands, [("signal", "signal"), ("band", "band [Hz]"), ("share_pct", "% of excess residual"),
                            ("peak_hz", "peak [Hz]"), ("coherent_input", "most coherent command"),
                            ("coherence", "coherence")]),
             "<h2>Where: time windows that contribute most</h2>",
             _table(d.where["windows"], [("start_s", "from [s]"), ("end_s", "to [s]"), ("share", "share of residual"),
                                         ("worst_signal", "worst signal"), ("pressure_bar", "mean pressure [bar]")]),
             "<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in d.notes) +
             f"<li>time offset {1e3 * d.alignment.offset_s:+.2f} ms (from {html.escape(d.alignment.signal)})</li>"
             f"<li>signals not in the recording: {html.escape(', '.join(d.unused_signals) or 'none')}</li>"
             f"<li>diagnosis took {d.wall_s:.1f} s</li></ul></body></html>"]
    path = out_dir / "report.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
