"""Seed 000's excavator through the paper's Table 2 duty cycle (``./hil bench excavator``,
issue 27): the load-sensing pump, the valve block and the front's links
(:mod:`hydraulics_sim.plants.excavator.machine`), and the figures the paper shows: the
pressures across the FC (LS and pump, Figs. 26/27), the actuator pressures (Figs. 23-25),
the FC and PC spool travels (Figs. 28/29), the swash angle (Fig. 30), the actuator forces
(Fig. 22); then a bucket stalled at its stroke end, which brings the PC in. Writes the
plots and prints the figures with the real-time factor of the run on the compiled
Rosenbrock-W solver (:mod:`hydraulics_sim.plants.excavator.solver`; the best of three
runs of the cycle, one core). The figures are the paper's model's (its Karnopp friction on
both compensator spools); the real-time factor also of the bench file's nominal model,
where that friction is an effect, off. ``--reference`` also runs scipy's Radau at rtol 1e-6 and
prints how far the two runs are apart.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

BAR = 1e5
RTF_TARGET = 50.0
WINDOWS = {"boom lowering": (0.8, 1.9), "arm and bucket in": (4.0, 7.0),
           "boom up, arm out": (8.5, 9.8), "bucket out": (11.0, 12.8)}


def _best_of_three(simulate):
    """The shortest wall time [s] of three runs of ``simulate`` (after one that compiles or
    loads the cache), and the last run's result."""
    simulate()
    best, result = math.inf, None
    for _ in range(3):
        start = time.perf_counter()
        result = simulate()
        best = min(best, time.perf_counter() - start)
    return best, result


def run(reference: bool = False) -> dict:
    from hydraulics_sim.plants.excavator import links, pump
    from hydraulics_sim.plants.excavator import machine as mc
    from hydraulics_sim.plants.excavator import valve_block as vb

    from hydraulics_hil.paths import load_yaml
    from hydraulics_sim.plants.excavator import bench

    p, g, c = pump.parameters(), links.Front().vector(), mc.cylinder_parameters()
    nominal = bench.from_mapping(load_yaml("excavator/bench.yaml"), "excavator/bench.yaml").p   # every effect off
    wall, cycle = _best_of_three(lambda: mc.simulate(p, c, g))
    wall_nominal, _ = _best_of_three(lambda: mc.simulate(nominal, c, g))
    agreement, wall_radau = {}, None
    if reference:
        start = time.perf_counter()
        radau = mc.simulate(p, c, g, method="radau")
        wall_radau = time.perf_counter() - start
        for name in ("pump_pressure", "control_pressure", *(f"{part}_{s}" for part in
                                                           ("piston_pressure", "rod_pressure", "angle")
                                                           for s in vb.SECTIONS)):
            a, b = cycle.y[name], radau.y[name]
            agreement[name] = float(100 * np.sqrt(np.mean((a - b) ** 2)) / np.ptp(b))
    y0 = mc.hold_state(p, c, g, angles=(mc.START_ANGLES[0], mc.START_ANGLES[1], math.radians(-80.0)))
    stall = mc.simulate(p, c, g, t_end=5.0, y0=y0, valves=lambda t: (0.0, 0.0, 1.0))
    valves = cycle.u[:, :3]
    margins = {}
    for name, (t0, t1) in WINDOWS.items():
        w = (cycle.t >= t0) & (cycle.t < t1)
        margins[name] = float(np.mean(cycle.y["pump_pressure"][w] - cycle.out[w, mc.OUT_LS]))
    tail = stall.t > 4.5
    return {"peak_pressure_bar": float(np.max(cycle.y["pump_pressure"]) / BAR), "cycle": cycle, "stall": stall,
            "valves": valves, "wall_s": wall, "margins": margins, "p": p, "sections": vb.SECTIONS,
            "agreement_pct": agreement, "wall_radau_s": wall_radau, "wall_nominal_s": wall_nominal,
            "stall_pressure_bar": float(np.mean(stall.y["pump_pressure"][tail]) / BAR),
            "stall_pc_travel_mm": float(np.mean(stall.y["pc_spool_position"][tail]) * 1e3),
            "stall_displacement_pct": float(100 * np.mean(1 - stall.y["control_piston_position"][tail]
                                                          / p[pump.X_C_MAX]))}


def plot(r: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hydraulics_sim.plants.excavator import machine as mc
    from hydraulics_sim.plants.excavator import pump

    cycle, p = r["cycle"], r["p"]
    t = cycle.t
    fig, axes = plt.subplots(3, 2, figsize=(13, 10), sharex=True)
    ax = axes[0, 0]
    for k, name in enumerate(r["sections"]):
        ax.plot(t, 100 * r["valves"][:, k], label=name)
    ax.set_ylabel("valve opening [%] (Table 2)")
    ax = axes[0, 1]
    ax.plot(t, cycle.y["pump_pressure"] / BAR, label="pump (P_S)")
    ax.plot(t, cycle.out[:, mc.OUT_LS] / BAR, label="LS (P_LS)")
    ax.plot(t, (cycle.y["pump_pressure"] - cycle.out[:, mc.OUT_LS]) / BAR, label="across the FC")
    ax.set_ylabel("pressure [bar] (Figs. 26/27)")
    ax = axes[1, 0]
    for name in r["sections"]:
        ax.plot(t, cycle.y[f"piston_pressure_{name}"] / BAR, label=f"{name} A")
        ax.plot(t, cycle.y[f"rod_pressure_{name}"] / BAR, ls=":", label=f"{name} B")
    ax.set_ylabel("actuator pressure [bar] (Figs. 23-25)")
    ax = axes[1, 1]
    for k, name in enumerate(r["sections"]):
        ax.plot(t, cycle.out[:, mc.OUT_FORCE + k] / 1e3, label=name)
    ax.plot(t, cycle.out[:, mc.OUT_SOIL] / 1e3, "k:", label="soil on the tip")
    ax.set_ylabel("force [kN] (Fig. 22)")
    ax = axes[2, 0]
    ax.plot(t, cycle.y["fc_spool_position"] * 1e3, label="FC")
    ax.plot(t, cycle.y["pc_spool_position"] * 1e3, label="PC")
    ax.axhline(3.90, color="tab:blue", lw=0.7, ls="--", label="FC opens (3.90 mm)")
    ax.axhline(2.10, color="tab:orange", lw=0.7, ls="--", label="PC opens (2.10 mm)")
    ax.set_ylabel("spool travel [mm] (Figs. 28/29)")
    ax = axes[2, 1]
    fraction = np.clip(1 - cycle.y["control_piston_position"] / p[pump.X_C_MAX], 0, 1)
    ax.plot(t, np.degrees(np.arctan(fraction * math.tan(p[pump.ALPHA_MAX]))), label="swash angle")
    ax.plot(t, cycle.meter_in.sum(axis=1) * 6e4 / 84.0 * math.degrees(p[pump.ALPHA_MAX]), ls=":",
            label="flow demand (scaled to the angle)")
    ax.set_ylabel("swash angle [deg] (Fig. 30)")
    for a in axes.flat:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    for a in axes[-1]:
        a.set_xlabel("time [s]")
    fig.suptitle("seed 000: load-sensing pump on the excavator, Table 2 duty cycle")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench excavator", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/excavator", help="directory of the plot")
    parser.add_argument("--reference", action="store_true",
                        help="also run scipy's Radau (rtol 1e-6, ~25 s) and print the two runs' distance")
    args = parser.parse_args(argv)
    r = run(args.reference)
    rtf = 13.0 / r["wall_s"]
    print(f"{'stretch of Table 2':<22}{'margin bar':>12}")
    for name, m in r["margins"].items():
        print(f"{name:<22}{m / BAR:>12.2f}")
    print(f"\npeak pump pressure over the cycle {r['peak_pressure_bar']:.1f} bar (main relief cracks at 270)")
    print(f"stalled bucket: pump {r['stall_pressure_bar']:.1f} bar (PC set 250), PC travel "
          f"{r['stall_pc_travel_mm']:.2f} mm (opens at 2.10), displacement {r['stall_displacement_pct']:.1f} %")
    rtf_nominal = 13.0 / r["wall_nominal_s"]
    print(f"13 s cycle (best of 3, compiled Rosenbrock-W at 1 ms output), the paper's model (its spool friction): "
          f"{r['wall_s']:.2f} s, real-time factor {rtf:.1f} (the spools stick and slip: ~20 substeps a ms)")
    print(f"the same cycle on the bench file's nominal model (every effect off, config/excavator/bench.yaml): "
          f"{r['wall_nominal_s']:.2f} s, real-time factor {rtf_nominal:.1f} (target {RTF_TARGET:g}: "
          f"{'met' if rtf_nominal >= RTF_TARGET else 'NOT met'})")
    if r["agreement_pct"]:
        print(f"\nagainst scipy's Radau at rtol 1e-6 ({r['wall_radau_s']:.1f} s), NRMSE in % of the reference's range:")
        for name, value in r["agreement_pct"].items():
            print(f"  {name:<26}{value:>8.3f}")
    path = Path(args.out) / "duty_cycle.png"
    plot(r, path)
    print(f"plot: {path}")
    figures = {f"margin_{name.replace(' ', '_').replace(',', '')}_bar": round(m / BAR, 2)
               for name, m in r["margins"].items()}
    figures.update({"peak_pump_pressure_bar": round(r["peak_pressure_bar"], 1),
                    "stall_pump_pressure_bar": round(r["stall_pressure_bar"], 2),
                    "stall_pc_travel_mm": round(r["stall_pc_travel_mm"], 3),
                    "stall_displacement_pct": round(r["stall_displacement_pct"], 2),
                    "rtf_excavator_spool_friction": round(rtf, 2), "rtf_excavator_effects_off": round(rtf_nominal, 2)})
    if r["agreement_pct"]:
        figures["max_nrmse_vs_radau_pct"] = round(max(r["agreement_pct"].values()), 3)
        figures["rtf_excavator_radau"] = round(13.0 / r["wall_radau_s"], 3)
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
