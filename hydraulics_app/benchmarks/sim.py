"""Plant solver benchmark (``./hil bench sim``).

Measures, in one run on this machine:
- real-time factor (simulated s per wall s, one core, 1 kHz output) of the
  detailed and the reduced model, all effects off and all on (each row the best of
  three passes over the table), on two scenarios:
  ``mixed`` (2 s: steps, sweep, load steps, both swash stops, cylinder motion)
  and ``sweep`` (10 s slow triangular sweep of seed 002 Fig. 6);
- batch throughput: 256 parameter sets (random effect magnitudes) on the mixed
  scenario in parallel (numba, all cores), simulated s per wall s summed, into one
  reused output buffer as the effect search runs its batches (and once with a fresh
  array per call);
- what each model effect adds to one call of the right-hand side (ns, at the states of
  the mixed run with every model effect on);
- the real-time factor of the servo pump of seed 001 (``espcs``, issue 26), effects off
  and the bench file's on, over its identification scenario;
- the real-time factor of seed 002's drive train (issue 28), detailed and reduced, over
  its open-loop drive cycle, and its accuracy against Radau (no target yet);
- the real-time factor of seed 000's whole excavator (issue 27) over the paper's Table 2
  cycle (13 s) on its compiled solver, the bench file's nominal model (target 50x) and
  with the paper's spool friction (no target: its stick-slip takes ~20 substeps a ms);
- the speed ratio to ``scipy.integrate.solve_ivp`` (Radau) at equal accuracy, on
  the configured bench and with every model effect on: both are scored against
  Radau at rtol 1e-8; the cheapest Radau tolerance that is at least as accurate
  as the fixed-step solver is timed against it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time

import numba as nb
import numpy as np

from hydraulics_sim.plants.ep_bench import scenarios
from hydraulics_sim.plants.ep_bench.bench import Bench, reference_simulate, simulate_batch
from hydraulics_sim.plants.ep_bench.effects import EFFECTS
from hydraulics_sim.plants.ep_bench import model as ep_bench
from hydraulics_sim.plants.ep_bench.layout import P
from hydraulics_sim.plants.ep_bench.bench import sensor_model

MODEL_EFFECTS = tuple(name for name, cls in EFFECTS.items() if cls.kind == "model")
SENSOR_EFFECTS = tuple(name for name, cls in EFFECTS.items() if cls.kind == "sensor")
ACCURACY_SIGNALS = ("displacement_ratio", "pump_pressure", "cylinder_position")
ROUNDS = 3  # passes over the real-time-factor table (best of each row)


def _best_time(function, repeats: int | None = None) -> tuple[float, object]:
    """Shortest wall time of ``repeats`` runs [s] and the last result. ``None``: as many
    runs as fill ~0.5 s (5 to 50): a virtual machine may run at half speed for
    stretches, and a best of 3 of a 2 ms run can catch none of its normal-speed ones."""
    start = time.perf_counter()
    result = function()
    best = time.perf_counter() - start
    if repeats is None:
        repeats = int(min(max(0.5 / max(best, 1e-9), 5), 50))
    for _ in range(repeats - 1):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


@nb.njit(cache=True)
def _rhs_loop(states, inputs, p, repeats):
    """``ep_bench.rhs`` at each of ``states`` (under ``inputs``), ``repeats`` times."""
    dy = np.empty(states.shape[1])
    total = 0.0
    for _ in range(repeats):
        for k in range(states.shape[0]):
            ep_bench.rhs(0.0, states[k], inputs[k], p, dy)
            total += dy[0]
    return total


def rhs_cost(bench: Bench, states: np.ndarray, inputs: np.ndarray) -> float:
    """ns per call of the right-hand side of ``bench`` at the given states (best of 20; the
    first, which may compile, is one of them)."""
    p = bench.parameter_vector()
    repeats = 10
    wall, _ = _best_time(lambda: _rhs_loop(states, inputs, p, repeats), 20)
    return wall / (repeats * states.shape[0]) * 1e9


def nrmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / max(np.ptp(b), 1e-300))


def worst_nrmse(result, reference) -> float:
    return max(nrmse(result[n], reference[n]) for n in ACCURACY_SIGNALS)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./hil bench sim", description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=256, help="parameter sets in the batch run")
    parser.add_argument("--quick", action="store_true", help="shorter runs (for a smoke test)")
    args = parser.parse_args(argv)
    figures: dict[str, float] = {}
    print(f"plant solver benchmark on {os.cpu_count()} cores (numba threads: "
          f"{os.environ.get('NUMBA_NUM_THREADS', 'all')})\n")
    base = Bench.from_config(effects=[])
    runs = {"mixed": scenarios.mixed(2.0), "sweep": scenarios.slow_sweep(4.0 if args.quick else 10.0)}
    Bench.from_config().simulate(runs["mixed"][:5])  # compile (or load the numba cache) outside the timing
    print(f"{'model':<9}{'effects':<9}{'scenario':<10}{'simulated s':>12}{'wall ms':>10}{'RTF':>9}{'substeps/step':>15}"
          f"{'of it sensors ms':>18}")
    rows = []
    for model in ("detailed", "reduced"):
        for label, effects in (("off", ()), ("all on", MODEL_EFFECTS + SENSOR_EFFECTS)):
            bench = base.with_model(model).with_effects(effects)
            sensors = sensor_model({n: bench.effect_values(n) for n in SENSOR_EFFECTS if n in effects}, 1e-3)
            for name, inputs in runs.items():
                rows.append({"model": model, "label": label, "effects": effects, "bench": bench, "sensors": sensors,
                             "name": name, "inputs": inputs, "wall": math.inf, "wall_sensors": math.inf})
    # ROUNDS passes over the table, each row's best kept: a host that runs at half speed
    # for stretches of seconds lets one pass take whole rows
    for _ in range(1 if args.quick else ROUNDS):
        for row in rows:
            def run(bench=row["bench"], inputs=row["inputs"], sensors=row["sensors"]):
                result = bench.simulate(inputs)
                sensors.measure(result.outputs)
                return result
            wall, result = _best_time(run)
            # the sensor chain's share (numba passes; with every sensor effect on, mostly the
            # Gaussian draws of sensor_noise: one per signal and sample)
            wall_sensors, _ = _best_time(lambda result=result, sensors=row["sensors"]: sensors.measure(result.outputs))
            row["wall"] = min(row["wall"], wall)
            row["wall_sensors"] = min(row["wall_sensors"], wall_sensors)
            row["substeps"] = result.substeps
    for row in rows:
        model, name, inputs, wall, wall_sensors = row["model"], row["name"], row["inputs"], row["wall"], row["wall_sensors"]
        simulated = inputs.shape[0] * 1e-3
        rtf = simulated / wall
        state = "on" if row["effects"] else "off"
        figures[f"rtf_{model}_{name}_effects_{state}"] = round(rtf, 1)
        figures[f"sensor_chain_{model}_{name}_effects_{state}_ns_per_step"] = round(wall_sensors / inputs.shape[0] * 1e9, 1)
        print(f"{model:<9}{row['label']:<9}{name:<10}{simulated:>12.1f}{wall * 1e3:>10.1f}{rtf:>9.0f}"
              f"{row['substeps'] / inputs.shape[0]:>15.2f}{wall_sensors * 1e3:>18.2f}")

    espcs_rtf(figures, 4.0 if args.quick else 12.0)
    drive_train_rtf(figures)
    excavator_rtf(figures)

    # what each model effect adds to one call of the right-hand side, at the states of the
    # mixed run with every model effect on (where a real-time budget goes)
    print(f"\n{'right-hand side, ns per call':<30}{'detailed':>10}{'reduced':>10}")
    costs = {}
    inputs_at = runs["mixed"][::10].copy()
    for model in ("detailed", "reduced"):
        everything = base.with_model(model).with_effects(MODEL_EFFECTS)
        states = everything.simulate(runs["mixed"]).states[::10].copy()
        costs[model] = {"off": rhs_cost(base.with_model(model), states, inputs_at)}
        for name in MODEL_EFFECTS:
            costs[model][name] = rhs_cost(base.with_model(model).with_effects([name]), states, inputs_at)
        costs[model]["all model effects"] = rhs_cost(everything, states, inputs_at)
        figures[f"rhs_ns_{model}_effects_off"] = round(costs[model]["off"], 1)
        figures[f"rhs_ns_{model}_model_effects_on"] = round(costs[model]["all model effects"], 1)
    for name in ("off",) + MODEL_EFFECTS + ("all model effects",):
        cells = [costs[m][name] if name == "off" else costs[m][name] - costs[m]["off"] for m in ("detailed", "reduced")]
        print(f"{name:<30}" + "".join((f"{c:.0f}" if name == "off" else f"{c:+.0f}").rjust(10) for c in cells))

    # batch: (a) the reference bench as configured, its physics parameters perturbed by
    # up to +-10 % (what a recalibration fit simulates); (b) every model effect on at a
    # random magnitude between 0 and 2x the configured one (what the effect search simulates)
    rng = np.random.default_rng(1)
    inputs = runs["mixed"]
    configured = Bench.from_config()
    recalibration = np.tile(configured.parameter_vector(), (args.batch, 1))
    for name in ("bulk_modulus", "line_volume", "load_valve_area", "magnet_force_gain", "feedback_spring_rate",
                 "restoring_spring_rate", "valve_area_gradient", "spool_viscous_damping"):
        recalibration[:, P[name]] *= rng.uniform(0.9, 1.1, args.batch)
    all_effects = Bench.from_config().with_effects(MODEL_EFFECTS)
    search = np.tile(all_effects.parameter_vector(), (args.batch, 1))
    for name in MODEL_EFFECTS:
        for key in EFFECTS[name].parameters:
            search[:, P[key]] *= rng.uniform(0.0, 2.0, args.batch)
    simulate_batch(search[:2], inputs[:5], configured.initial_state())
    # each batch writes into one output buffer, as the effect search does (candidates.window_sse:
    # batch after batch into the same array); the last row, a fresh array per call, shows
    # what paging in 115 MB costs each time
    buffer = np.empty((args.batch, inputs.shape[0], ep_bench.OUT_WIDTH))
    print(f"\n{'batch (mixed 2 s)':<44}{'sets':>6}{'wall s':>9}{'simulated s/s':>15}")
    for label, key, params, out in (
            ("configured bench, physics +-10 %", "batch_recalibration", recalibration, buffer),
            ("all effects on, random magnitudes", "batch_all_effects", search, buffer),
            ("configured, a fresh output array per call", "batch_recalibration_fresh_out", recalibration, None)):
        # best of 5 (~0.5 s each): a host may run at half speed for stretches
        wall, _ = _best_time(lambda params=params, out=out: simulate_batch(
            params, inputs, configured.initial_state(), out=out), 5)
        throughput = args.batch * inputs.shape[0] * 1e-3 / wall
        figures[f"{key}_simulated_s_per_wall_s"] = round(throughput, 1)
        print(f"{label:<44}{args.batch:>6}{wall:>9.2f}{throughput:>15.0f}")
    figures["batch_size"] = args.batch

    # solve_ivp at equal accuracy (scored against Radau rtol 1e-8): the configured bench,
    # and every model effect on (stick-slip of three frictions: the solver's hardest case)
    short = scenarios.mixed(0.5)
    for label, suffix, bench in (("configured bench", "", Bench.from_config()),
                                 ("all model effects on", "_all_effects", Bench.from_config().with_effects(MODEL_EFFECTS))):
        t_ref, reference = _best_time(lambda bench=bench: reference_simulate(bench, short, rtol=1e-8), 1)
        t_fixed, fixed = _best_time(lambda bench=bench: bench.simulate(short))
        e_fixed = worst_nrmse(fixed, reference)
        print(f"\n{label}, detailed model: accuracy on mixed 0.5 s vs Radau rtol 1e-8 ({t_ref:.1f} s): "
              f"fixed-step worst NRMSE {100 * e_fixed:.3f} % in {t_fixed * 1e3:.1f} ms")
        print(f"{'solve_ivp Radau rtol':>22}{'worst NRMSE %':>15}{'wall s':>9}")
        matched = None
        for rtol in (1e-3, 1e-4, 1e-5, 1e-6):
            t_ivp, result = _best_time(lambda rtol=rtol, bench=bench: reference_simulate(bench, short, rtol=rtol), 1)
            error = worst_nrmse(result, reference)
            print(f"{rtol:>22.0e}{100 * error:>15.3f}{t_ivp:>9.2f}")
            if error <= e_fixed:
                matched = (rtol, t_ivp)
                break
        if matched is None:
            matched = (rtol, t_ivp)
            print("  (no tested Radau tolerance reached the fixed-step accuracy; ratio to the tightest tried)")
        ratio = matched[1] / t_fixed
        figures[f"fixed_step_worst_nrmse_pct{suffix}"] = round(100 * e_fixed, 4)
        figures[f"solve_ivp_matching_rtol{suffix}"] = matched[0]
        figures[f"speedup_vs_solve_ivp_equal_accuracy{suffix}"] = round(ratio, 1)
        print(f"fixed-step solver is {ratio:.0f}x faster than solve_ivp (Radau, rtol {matched[0]:.0e}) "
              f"at equal or better accuracy")
    met = targets(figures)
    figures["targets_met"] = sum(ok for *_rest, ok in met)
    figures["targets_total"] = len(met)
    print(json.dumps(figures))
    return 0


def espcs_rtf(figures: dict[str, float], duration: float) -> None:
    """The servo pump of seed 001 (issue 26): its compiled step over its identification
    scenario at 1 kHz output (8 substeps each), effects off and the bench file's on, best
    of ROUNDS x 3 runs."""
    from hydraulics_sim.plants.espcs import model as espcs
    from hydraulics_sim.plants.espcs import scenarios as espcs_scenarios
    from hydraulics_sim.plants.espcs.bench import ESPCSBench

    tables = espcs.Tables()
    t = (tables.hold_p, tables.hold_forward, tables.hold_reverse, tables.friction_v, tables.friction_f)
    inputs = espcs_scenarios.identification(duration, 1e-3, 0)
    print(f"\n{'servo pump (espcs)':<20}{'effects':<40}{'simulated s':>12}{'wall ms':>10}{'RTF':>9}")
    for label, effects in (("off", []), ("on", None)):
        bench = ESPCSBench.from_config(effects=effects)
        params, y0 = bench.parameter_vector()[None, :], bench.initial_state()[None, :]
        out = np.empty((1, inputs.shape[0], len(espcs.OUTPUTS) + len(espcs.EXTRA)))
        espcs.simulate_batch(y0, inputs[:5], params, *t, 1e-3, out[:, :5])   # compile / load the cache
        wall = min(_best_time(lambda: espcs.simulate_batch(y0, inputs, params, *t, 1e-3, out))[0] for _ in range(ROUNDS))
        rtf = duration / wall
        figures[f"rtf_espcs_effects_{label}"] = round(rtf, 1)
        names = "none" if label == "off" else f"the bench file's {len(bench.enabled)} (maps, fluctuation)"
        print(f"{'':<20}{names:<40}{duration:>12.1f}{wall * 1e3:>10.1f}{rtf:>9.0f}")
    # the substep's own error: the same run at a fifth of the substep (the drive's discrete
    # loops then run 5x faster too, so this bounds the solver and the drive's sampling together)
    fine_params = params.copy()
    fine_params[0, espcs.P["substep_s"]] /= 5.0
    fine = np.empty_like(out)
    espcs.simulate_batch(y0, inputs, fine_params, *t, 1e-3, fine)
    outputs = slice(0, len(espcs.OUTPUTS))
    span = np.ptp(fine[0, :, outputs], axis=0)
    nrmse = np.sqrt(np.mean((out[0, :, outputs] - fine[0, :, outputs]) ** 2, axis=0)) / np.where(span > 0, span, 1.0)
    worst = int(np.argmax(nrmse))
    figures["espcs_substep_worst_nrmse_pct"] = round(100 * float(nrmse[worst]), 4)
    print(f"substep {1e6 * params[0, espcs.P['substep_s']]:.0f} us against a fifth of it, effects on: worst NRMSE "
          f"{100 * nrmse[worst]:.4f} % ({espcs.OUTPUTS[worst]})")


def drive_train_rtf(figures: dict[str, float]) -> None:
    """Seed 002's drive train (issue 28): its compiled solver over the 10 s open-loop drive
    cycle at 1 kHz output, the secondary's speed prescribed (the paper's case), detailed
    and reduced, best of ROUNDS x 3 runs; and the detailed run's accuracy against Radau
    (rtol 1e-6) on the cycle's first 2 s."""
    from hydraulics_sim.plants.drive_train.scenarios import drive_cycle
    from hydraulics_sim.plants.drive_train.train import DriveTrain, reference_simulate, simulate as train_simulate

    inputs = drive_cycle()
    duration = inputs.shape[0] * 1e-3
    print(f"\n{'drive train (seed 002)':<24}{'model':<36}{'simulated s':>12}{'wall ms':>10}{'RTF':>9}")
    for model in ("detailed", "reduced"):
        train = DriveTrain.from_config(model=model).with_vehicle(False)
        y0 = train.initial_state(100.0)
        train_simulate(train, inputs[:5], y0=y0)   # compile / load the cache
        wall = min(_best_time(lambda train=train, y0=y0: train_simulate(train, inputs, y0=y0))[0]
                   for _ in range(ROUNDS))
        figures[f"rtf_drive_train_{model}"] = round(duration / wall, 1)
        print(f"{'':<24}{model + ' (units: bench file effects)':<36}{duration:>12.1f}"
              f"{wall * 1e3:>10.1f}{duration / wall:>9.0f}")
    train = DriveTrain.from_config().with_vehicle(False)
    short = inputs[:2000]
    fast = train_simulate(train, short, y0=train.initial_state(100.0))
    ref = reference_simulate(train, short, y0=train.initial_state(100.0))
    worst = max((nrmse(ref[n], fast[n]), n) for n in ("high_pressure", "primary_shaft_speed", "swash_angle_1",
                                                        "swash_angle_2", "secondary_torque"))
    figures["drive_train_worst_nrmse_vs_radau_pct"] = round(100 * worst[0], 4)
    print(f"detailed model against Radau rtol 1e-6, the cycle's first 2 s: worst NRMSE {100 * worst[0]:.4f} % "
          f"({worst[1]})")


def excavator_rtf(figures: dict[str, float]) -> None:
    """Seed 000's excavator (issue 27): the pump, valve block and front through Table 2
    (13 s) on the compiled Rosenbrock-W solver at 1 kHz output, best of ROUNDS runs: the
    bench file's nominal model (every effect off) and the paper's model (its Karnopp
    friction on both compensator spools: the ``fc_friction`` and ``pc_friction`` effects).
    Its accuracy against Radau: ``./hil bench excavator --reference``."""
    from hydraulics_hil.paths import load_yaml
    from hydraulics_sim.plants.excavator import bench, pump
    from hydraulics_sim.plants.excavator import machine as mc

    nominal = bench.from_mapping(load_yaml("excavator/bench.yaml"), "excavator/bench.yaml")
    for label, key, p in (("bench file, effects off", "effects_off", nominal.p),
                          ("the paper's spool friction on", "spool_friction", pump.parameters())):
        mc.simulate(p, nominal.c, nominal.g, t_end=0.01)   # compile / load the cache
        wall = min(_best_time(lambda p=p: mc.simulate(p, nominal.c, nominal.g), 1)[0] for _ in range(ROUNDS))
        figures[f"rtf_excavator_table_2_{key}"] = round(13.0 / wall, 1)
        print(f"{'excavator (seed 000)' if key == 'effects_off' else '':<24}{'Table 2, ' + label:<36}{13.0:>12.1f}"
              f"{wall * 1e3:>10.1f}{13.0 / wall:>9.0f}")


# the plant simulation's speed targets (issue 3; the servo pump's, issue 26):
# (what, figure keys (the worst counts), target)
TARGETS = (
    ("detailed model RTF, every row", ("rtf_detailed_mixed_effects_off", "rtf_detailed_sweep_effects_off",
                                       "rtf_detailed_mixed_effects_on", "rtf_detailed_sweep_effects_on"), 300.0),
    ("reduced model RTF, every row", ("rtf_reduced_mixed_effects_off", "rtf_reduced_sweep_effects_off",
                                      "rtf_reduced_mixed_effects_on", "rtf_reduced_sweep_effects_on"), 1500.0),
    ("batch of 256, configured +-10 % [sim s/s]", ("batch_recalibration_simulated_s_per_wall_s",), 1000.0),
    ("speed ratio to solve_ivp at equal accuracy", ("speedup_vs_solve_ivp_equal_accuracy",
                                                    "speedup_vs_solve_ivp_equal_accuracy_all_effects"), 40.0),
    ("servo pump (espcs) RTF, effects off and on", ("rtf_espcs_effects_off", "rtf_espcs_effects_on"), 500.0),
    ("excavator RTF, Table 2, effects off (issue 27)", ("rtf_excavator_table_2_effects_off",), 50.0),
)


def targets(figures: dict[str, float]) -> list[tuple[str, float, float, bool]]:
    """Print the targets against this run's figures; ``(what, worst measured, target, met)``."""
    print(f"\n{'target (issues 3, 26, 27)':<46}{'worst here':>12}{'target':>9}  met")
    rows = []
    for what, keys, target in TARGETS:
        worst = min(figures[k] for k in keys)
        rows.append((what, worst, target, worst >= target))
        print(f"{what:<46}{worst:>12.0f}{target:>9.0f}  {'yes' if worst >= target else 'NO'}")
    print(f"(a right-hand-side call takes {figures['rhs_ns_reduced_effects_off']:.0f} ns here, reduced model, "
          f"effects off: the figures scale with it; the all-effects batch, "
          f"{figures['batch_all_effects_simulated_s_per_wall_s']:.0f} sim s/s, has no target)")
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
