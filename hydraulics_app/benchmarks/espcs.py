"""Servo pump pressure control (``./hil bench espcs``): PID against the compound control
of seed 001 (Yan et al., Processes 2022, 10, 786) on the ESPCS plant, on the documented
scenario of :mod:`hydraulics_ctrl.servo_pump` (cylinder-pressure steps 3-5-8-6-4-2 MPa,
5 s each, a 5 MPa/s reference, the bench file's nonlinearities on, 5 kPa transducer
noise), on the bench file's pump and on a worn one (+30 % leakage), each over several
noise seeds (the worst kept). Prints a table, writes a plot of the two controllers'
pressures and errors, and ends with one JSON line.

The paper: +-0.12 MPa with PID, +-0.037 MPa with the compound control, no overshoot.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hydraulics_ctrl import servo_pump
from hydraulics_sim.plants.espcs.bench import ESPCSBench
from hydraulics_sim.plants.espcs.plant import ESPCSPlant

PAPER_PID_MPA, PAPER_COMPOUND_MPA = 0.12, 0.037


def plot(runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    first = runs["pid"]
    t = first["trace"].time
    top.plot(t, first["reference"] / 1e6, "k--", lw=1, label="reference (rate-limited set point)")
    for name, colour in (("pid", "tab:red"), ("compound", "tab:blue")):
        r = runs[name]
        top.plot(t, r["trace"].true["cylinder_pressure_1"] / 1e6, color=colour, lw=1, label=name)
        bottom.plot(t, (r["trace"].true["cylinder_pressure_1"] - r["reference"]) / 1e6, color=colour, lw=0.8,
                    label=f"{name}: max |error| {r['accuracy_mpa']:.3f} MPa")
    for bound, style in ((PAPER_PID_MPA, ":"), (PAPER_COMPOUND_MPA, "-.")):
        for sign in (1, -1):
            bottom.axhline(sign * bound, color="grey", ls=style, lw=0.8)
    top.set_ylabel("chamber 1 pressure [MPa]")
    bottom.set_ylabel("p1 - reference [MPa]")
    bottom.set_xlabel("time [s]")
    bottom.set_ylim(-0.2, 0.2)
    top.legend(loc="upper right")
    bottom.legend(loc="upper right", title="grey: the paper's +-0.12 (PID) and +-0.037 MPa (compound)")
    top.set_title("ESPCS cylinder-pressure control, bench file's pump (seed 001 sec. 4.2.5)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./hil bench espcs", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds per row (the worst is reported)")
    parser.add_argument("--worn", type=float, default=0.3, help="the worn pump's extra leakage (0.3: +30 %%)")
    parser.add_argument("--out", default="runs/espcs", help="where the plot goes")
    args = parser.parse_args(argv)
    bench = ESPCSBench.from_config()
    worn = bench.with_effects(list(bench.enabled) + ["pump_leakage"], pump_leakage=args.worn / 0.3)
    start = time.perf_counter()
    print(f"ESPCS pressure control: levels {', '.join(f'{p / 1e6:g}' for p in servo_pump.LEVELS_PA)} MPa, "
          f"{servo_pump.HOLD_S:g} s each, reference {servo_pump.RAMP_PA_S / 1e6:g} MPa/s, noise "
          f"{servo_pump.NOISE_PA / 1e3:g} kPa rms, effects on: {', '.join(bench.enabled)}; worst of {args.seeds} seeds\n")
    print(f"{'pump':<10}{'controller':<20}{'accuracy MPa':>13}{'steady band MPa':>17}{'overshoot %':>13}"
          f"{'peak current A':>16}{'leakage est. x':>16}")
    figures: dict[str, float] = {}
    shown = {}
    for pump, rig in (("nominal", bench), ("worn", worn)):
        for name in servo_pump.controllers(bench):
            worst = None
            for seed in range(args.seeds):
                controller = servo_pump.controllers(bench)[name]
                r = servo_pump.pressure_steps(controller, ESPCSPlant(rig), seed=seed)
                r["leakage"] = getattr(controller, "leakage", bench.physics["pump_leakage_coefficient_m3_s_pa"])
                if worst is None or r["accuracy_mpa"] > worst["accuracy_mpa"]:
                    worst = r
                if pump == "nominal" and seed == 0:
                    shown[name] = r
            estimate = worst["leakage"] / bench.physics["pump_leakage_coefficient_m3_s_pa"]
            print(f"{pump:<10}{name:<20}{worst['accuracy_mpa']:>13.4f}{worst['steady_band_mpa']:>17.4f}"
                  f"{worst['overshoot_pct']:>13.2f}{worst['max_current_a']:>16.1f}"
                  f"{estimate if name == 'compound_adaptive' else float('nan'):>16.2f}")
            key = name if pump == "nominal" else f"{name}_worn"
            figures[f"{key}_accuracy_mpa"] = round(worst["accuracy_mpa"], 4)
            figures[f"{key}_overshoot_pct"] = round(worst["overshoot_pct"], 2)
            if name == "compound_adaptive":
                figures[f"{key}_leakage_estimate_x"] = round(estimate, 3)
    for suffix in ("", "_worn"):
        figures[f"pid_to_compound_ratio{suffix}"] = round(figures[f"pid{suffix}_accuracy_mpa"]
                                                          / figures[f"compound{suffix}_accuracy_mpa"], 2)
    met = [("compound accuracy <= 0.037 MPa (paper)", max(figures["compound_accuracy_mpa"],
                                                          figures["compound_worn_accuracy_mpa"]) <= PAPER_COMPOUND_MPA),
           ("compound >= 3x better than our PID", min(figures["pid_to_compound_ratio"],
                                                      figures["pid_to_compound_ratio_worn"]) >= 3.0),
           ("compound overshoot <= 1 %", max(figures["compound_overshoot_pct"],
                                            figures["compound_worn_overshoot_pct"]) <= 1.0)]
    print(f"\nPID / compound: {figures['pid_to_compound_ratio']:.1f}x (worn pump {figures['pid_to_compound_ratio_worn']:.1f}x); "
          f"paper: {PAPER_PID_MPA / PAPER_COMPOUND_MPA:.1f}x")
    for what, ok in met:
        print(f"  {what:<44}{'yes' if ok else 'NO'}")
    path = Path(args.out) / "pressure_control.png"
    plot(shown, path)
    print(f"plot: {path}")
    figures["targets_met"] = sum(ok for _, ok in met)
    figures["targets_total"] = len(met)
    figures["wall_s"] = round(time.perf_counter() - start, 1)
    print(json.dumps(figures))
    return 0 if all(ok for _, ok in met) else 1


if __name__ == "__main__":
    raise SystemExit(main())
