"""Torque control of seed 002's drive train (``./hil bench drive-train``, issue 28): the
cascade PID baseline against the model-based law (:mod:`hydraulics_ctrl.drive_train`) on
one documented driver cycle, closed loop on the plant (the compiled detailed model with
its vehicle, step by step as the sim node runs it), control at 1 kHz.

The cycle (:data:`DRIVER_CYCLE`, wheel torque requests, ramped at 3500 N m/s as a pedal
moves): the engine starts (2 s at 0), the van accelerates at 700 N m, cruises at 200 N m,
brakes at -500 N m (the secondary pumps, the primary motors the engine), rolls. Figures: the wheel-torque error (RMS and peak
over the cycle from the first request on), the highest pressure (the relief cracks at 35
MPa), the engine speed's range, the computing time per control cycle.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

# (end [s], wheel torque request [N m])
DRIVER_CYCLE = ((2.0, 0.0), (7.0, 700.0), (11.0, 200.0), (14.0, -500.0), (16.0, 0.0))
PRESSURE_LIMIT_PA = 3.5e7


PEDAL_RATE_NM_S = 3500.0   # the driver's request changes at most this fast (700 N m in 0.2 s)


def request(t: float, cycle=DRIVER_CYCLE) -> float:
    """The wheel torque request at ``t`` [N m]: the cycle's levels, ramped at PEDAL_RATE_NM_S
    from one to the next."""
    begin, level = 0.0, cycle[0][1]
    for end, torque in cycle:
        if t < end:
            return level + max(min(torque - level, PEDAL_RATE_NM_S * (t - begin)), -PEDAL_RATE_NM_S * (t - begin))
        begin, level = end, torque
    return cycle[-1][1]


def run_cycle(kind: str, cycle=DRIVER_CYCLE, dt: float = 1e-3, config: str = "drive_train/train.yaml") -> dict:
    """The closed loop of ``kind`` (``pid`` or ``model``) over ``cycle``; time series and figures."""
    from hydraulics_ctrl.drive_train import DriveTrainTorqueControl
    from hydraulics_sim.plants.drive_train.plant import DriveTrainPlant
    from hydraulics_sim.plants.drive_train.train import DriveTrain

    train = DriveTrain.from_config(config)
    plant = DriveTrainPlant(train)
    control = DriveTrainTorqueControl.from_train(train, kind)
    names = plant.sensor_names
    n = int(round(cycle[-1][0] / dt))
    wanted, wheel, pressure, engine, swash_1, swash_2, torque_request = (np.empty(n) for _ in range(7))
    compute = 0.0
    for k in range(n):
        t = k * dt
        sensors = dict(zip(names, plant.sensors()))
        start = time.perf_counter()
        command = control.command(request(t, cycle), sensors, dt)
        compute = max(compute, time.perf_counter() - start) if k > 10 else compute
        plant.step(np.array([command[c] for c in plant.command_names]), dt)
        true = plant.true_outputs()
        wanted[k] = request(t, cycle)
        wheel[k] = -true["secondary_torque"] * train.train["axle_ratio"]   # the torque the wheels get [N m]
        pressure[k] = true["high_pressure"]
        engine[k] = true["primary_shaft_speed"]
        swash_1[k], swash_2[k] = true["swash_angle_1"], true["swash_angle_2"]
        torque_request[k] = command["engine_torque_request"]
    scored = np.arange(n) * dt >= cycle[0][0]
    error = wanted[scored] - wheel[scored]
    return {"time": np.arange(n) * dt, "wanted": wanted, "wheel": wheel, "pressure": pressure, "engine": engine,
            "swash_angle_1": swash_1, "swash_angle_2": swash_2, "engine_torque_request": torque_request,
            "rms_error_nm": float(np.sqrt(np.mean(error ** 2))), "peak_error_nm": float(np.max(np.abs(error))),
            "max_pressure_pa": float(pressure.max()), "engine_speed_range": (float(engine[scored].min()),
                                                                             float(engine[scored].max())),
            "worst_cycle_compute_s": compute}


def plot(runs: dict, path: Path) -> None:
    """Wheel torque (wanted and got), high pressure and both swash angles over the cycle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    t = runs["model"]["time"]
    axes[0].plot(t, runs["model"]["wanted"], "k--", label="request")
    for kind, style in (("pid", "tab:red"), ("model", "tab:blue")):
        r = runs[kind]
        axes[0].plot(t, r["wheel"], color=style, label=f"{kind} (RMS error {r['rms_error_nm']:.0f} N m)")
        axes[1].plot(t, r["pressure"] / 1e6, color=style, label=kind)
        axes[2].plot(t, r["swash_angle_1"], color=style, label=f"{kind}: primary")
        axes[2].plot(t, r["swash_angle_2"], color=style, ls=":", label=f"{kind}: secondary")
    axes[1].axhline(PRESSURE_LIMIT_PA / 1e6, color="k", lw=0.8, label="relief cracks")
    axes[0].set_ylabel("wheel torque [N m]")
    axes[1].set_ylabel("high pressure [MPa]")
    axes[2].set_ylabel("swash angle [rad]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle("seed 002 drive train: wheel-torque control, cascade PID vs model-based")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench drive-train", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/drive_train", help="directory of the plot")
    args = parser.parse_args(argv)
    print(f"{'law':<8}{'RMS error N m':>15}{'peak N m':>10}{'max p MPa':>11}{'engine rad/s':>16}{'cycle ms':>10}")
    figures: dict[str, float] = {}
    runs = {}
    for kind in ("pid", "model"):
        r = runs[kind] = run_cycle(kind)
        lo, hi = r["engine_speed_range"]
        print(f"{kind:<8}{r['rms_error_nm']:>15.1f}{r['peak_error_nm']:>10.0f}{r['max_pressure_pa'] / 1e6:>11.2f}"
              f"{lo:>8.0f}..{hi:<6.0f}{1e3 * r['worst_cycle_compute_s']:>10.3f}")
        figures[f"{kind}_rms_torque_error_nm"] = round(r["rms_error_nm"], 2)
        figures[f"{kind}_peak_torque_error_nm"] = round(r["peak_error_nm"], 1)
        figures[f"{kind}_max_pressure_mpa"] = round(r["max_pressure_pa"] / 1e6, 3)
        figures[f"{kind}_worst_cycle_compute_ms"] = round(1e3 * r["worst_cycle_compute_s"], 3)
    ratio = runs["pid"]["rms_error_nm"] / runs["model"]["rms_error_nm"]
    figures["rms_ratio_pid_to_model"] = round(ratio, 2)
    below = all(r["max_pressure_pa"] < PRESSURE_LIMIT_PA for r in runs.values())
    print(f"\nmodel-based {ratio:.2f}x better in RMS (target >= 2); pressure below {PRESSURE_LIMIT_PA / 1e6:g} MPa: "
          f"{'yes' if below else 'NO'}")
    path = Path(args.out) / "torque_control.png"
    plot(runs, path)
    print(f"plot: {path}")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
