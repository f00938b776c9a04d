"""``./hil bench diagnosis``: the blinded benchmark of the gap diagnosis.

1. The generator (:mod:`hydraulics_app.rig_recordings`) records cases from the
   virtual rig with hidden effects and writes the answer key to its own file.
2. The diagnosis sees only each recording and the nominal sim configuration
   (no effects on); its JSON summaries go to ``diagnoses/``.
3. The scorer (:func:`score`) reads the summaries and the key: top-1 accuracy,
   false positives on the no-effect cases, two-effect accuracy, held-out gap
   shrink where the effect was named right. Then one 60 s recording is timed
   with every candidate.

Both rigs by default: the project's own model (the inverse crime: an upper bound) and
the variant rig of :mod:`hydraulics_app.rig_recordings` (not the diagnosis's model).
``--plant`` runs another plant's cases (the EP bench and the servo pump have a variant rig),
scored in the same table.

    ./hil bench diagnosis [--rig both|own|variant] [--cases 30] [--duration 24] [--out runs/blinded]
    ./hil bench diagnosis --plant fixed_pump_line --cases 12 --duration 16
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from hydraulics_hil.paths import load_yaml

NO_EFFECT_VERDICTS = ("no_gap", "unexplained", "recalibrate")   # verdicts that name no effect
RECALIBRATION = "recalibrate_nominal"   # named beside an effect or alone: not an effect, never scored as one


def score(diagnoses_dir: str | Path, key_path: str | Path) -> dict:
    """Compare the diagnoses' summaries with the answer key."""
    key = json.loads(Path(key_path).read_text())
    rows = []
    for case in key["cases"]:
        summary = json.loads((Path(diagnoses_dir) / f"{case['case']}.json").read_text())
        hidden = sorted(case["effects"])
        named = [n for n in summary["outcome"]["named"] if n != RECALIBRATION] \
            if summary["outcome"]["verdict"] not in NO_EFFECT_VERDICTS else []
        rows.append({"case": case["case"], "hidden": hidden, "magnitudes": case["effects"], "named": named,
                     "verdict": summary["outcome"]["verdict"],
                     "top1_right": bool(hidden) and bool(named) and named[0] in hidden,
                     "all_right": sorted(named) == hidden,
                     "shrink_pct": summary["how_far"].get("shrink_pct"),
                     "gap_before_pct": summary["how_far"]["before_pct"], "wall_s": summary["wall_s"]})
    with_effect = [r for r in rows if r["hidden"]]
    none = [r for r in rows if not r["hidden"]]
    two = [r for r in rows if len(r["hidden"]) == 2]
    right = [r for r in with_effect if r["top1_right"] and r["shrink_pct"] is not None]
    return {"cases": rows, "n_cases": len(rows), "n_effect_types": len({e for r in rows for e in r["hidden"]}),
            "top1_accuracy_pct": 100 * np.mean([r["top1_right"] for r in with_effect]) if with_effect else float("nan"),
            "false_positives_no_effect": sum(bool(r["named"]) for r in none), "n_no_effect": len(none),
            "exact_set_pct": 100 * np.mean([r["all_right"] for r in with_effect]) if with_effect else float("nan"),
            "two_effect_accuracy_pct": 100 * np.mean([r["all_right"] for r in two]) if two else float("nan"),
            "two_effect_top1_pct": 100 * np.mean([r["top1_right"] for r in two]) if two else float("nan"),
            "n_two_effect": len(two),
            "median_shrink_named_right_pct": float(np.median([r["shrink_pct"] for r in right])) if right else float("nan")}


def _print_rig(rig: str, figures: dict, duration: float, generated: float, plant: str = "ep_bench") -> None:
    print(f"\n{plant}, {rig} rig: {figures['n_cases']} recordings of {duration:g} s, {figures['n_effect_types']} effect types "
          f"hidden (generation {generated:.0f} s). "
          f"{RIG_TEXT['variant_other' if rig == 'variant' and plant != 'ep_bench' else rig]}\n")
    print(f"{'case':<16} {'hidden (x configured magnitude)':<50} {'named':<40} {'shrink %':>8}")
    for r in figures["cases"]:
        hidden = ", ".join(k if k.startswith("sensor_delay") else f"{k} x{v:.2f}"
                           for k, v in r["magnitudes"].items()) or "none"
        mark = "ok" if (r["all_right"] if r["hidden"] else not r["named"]) else ("top1" if r["top1_right"] else "WRONG")
        shrink = f"{r['shrink_pct']:.0f}" if r["shrink_pct"] is not None else "-"
        print(f"{r['case']:<16} {hidden:<50} {', '.join(r['named']) or '-':<40} {shrink:>8}  {mark}")
    print(f"\n{rig}: top-1 accuracy (cases with a hidden effect) {figures['top1_accuracy_pct']:.1f} %   (target >= 90 %)")
    print(f"{rig}: exact set named                          {figures['exact_set_pct']:.1f} %   (target >= 80 %)")
    print(f"{rig}: two-effect cases, both named             {figures['two_effect_accuracy_pct']:.1f} % of "
          f"{figures['n_two_effect']}   (target >= 67 %)")
    print(f"{rig}: false alarms on no-effect cases          {figures['false_positives_no_effect']} of "
          f"{figures['n_no_effect']}   (target 0)")
    print(f"{rig}: median held-out gap shrink, named right  {figures['median_shrink_named_right_pct']:.1f} %   "
          f"(target >= 80 %)")


RIG_TEXT = {"own": "The project's own model with the effects as the candidates have them (the inverse crime: "
                   "an upper bound).",
            "variant": "Not the diagnosis's model: nominal values drawn inside the bench file's tolerances, "
                       "other effect shapes (Tustin-like Stribeck curves, a LuGre cylinder seal, turbulent leakage, "
                       "...), per-channel latencies, coloured noise and drift (hydraulics_app.rig_recordings).",
            # another plant's variant: the same sensor side, its own nominal values; its effects
            # keep the bench file's forms (the servo pump's maps are tables) but for the speed
            # fluctuation's load/speed split
            "variant_other": "Not the diagnosis's model: nominal values drawn inside the bench file's "
                             "tolerances, per-channel latencies, coloured noise and drift; the effects in the "
                             "bench file's forms but for their sizes (and the servo pump's speed-fluctuation "
                             "split): partly the candidates' own (hydraulics_app.rig_recordings)."}


def run_rig(rig: str, out: Path, n_cases: int, duration: float, seed: int,
            plant_config: str = "ep_bench/bench.yaml") -> dict:
    """Generate the ``rig``'s cases of the plant of ``plant_config`` under ``out``,
    diagnose each one blind against that bench file, score them."""
    from hydraulics_app.rig_recordings import generate
    from hydraulics_sim.diagnosis import diagnose

    key = out / "key" / "answer_key.json"        # the diagnosis below is never given this path
    key.parent.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    generate(out, n_cases, duration, seed, plant_config, key_path=key, variant=rig == "variant")
    generated = time.monotonic() - started
    diag_dir = out / "diagnoses"
    diag_dir.mkdir(exist_ok=True)
    # the cases this run wrote (a folder used before may hold others)
    recordings = [out / "recordings" / f"{c['case']}.csv" for c in json.loads(key.read_text())["cases"]]
    for i, csv_path in enumerate(recordings):
        result = diagnose(csv_path, plant_config, effects=[], progress=False)
        (diag_dir / f"{csv_path.stem}.json").write_text(json.dumps(result.summary(), default=float))
        print(f"[{rig} {i + 1}/{len(recordings)}] {csv_path.stem}: {result.outcome['verdict']:<11} "
              f"{','.join(result.outcome['named']) or '-':<40} {result.wall_s:5.1f} s", flush=True)
    figures = score(diag_dir, key)
    (out / "score.json").write_text(json.dumps(figures, indent=1, default=float))
    _print_rig(rig, figures, duration, generated, load_yaml(plant_config).get("plant", "ep_bench"))
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench diagnosis", description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=30, help="cases per rig")
    parser.add_argument("--duration", type=float, default=24.0, help="seconds per recording")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rig", choices=("both", "own", "variant"), default="both",
                        help="own: the project's model as the rig; variant: a rig that is not the model")
    parser.add_argument("--plant", default="ep_bench",
                        help="the plant whose rig is recorded (a name from hydraulics_sim.plants.PLANTS; "
                             "another than ep_bench: its own rig only)")
    parser.add_argument("--out", default="runs/blinded")
    parser.add_argument("--speed-duration", type=float, default=60.0, help="length of the timed recording [s] (0: skip)")
    args = parser.parse_args(argv)
    if args.cases < 1 or not args.duration >= 12:
        parser.error(f"--cases must be at least 1 and --duration at least 12 s (the diagnosis needs a warm-up and "
                     f"a training and a held-out block of 4 s each; got {args.cases}, {args.duration})")
    from hydraulics_app.rig_recordings import generate, hidden_types
    from hydraulics_sim.diagnosis import diagnose
    from hydraulics_sim.plants import PLANTS, plant_files

    if args.plant not in PLANTS:
        parser.error(f"--plant: unknown plant {args.plant!r} (known: {', '.join(sorted(PLANTS))})")
    from hydraulics_sim.plants import plant_package
    if not hasattr(plant_package(args.plant), "DIAGNOSIS"):
        parser.error(f"--plant: the {args.plant} plant has no gap diagnosis yet (its package names no DIAGNOSIS)")
    plant_config = plant_files(args.plant).bench
    from hydraulics_app.rig_recordings import PLANT_DELAY_CHANNELS
    if args.plant not in ("ep_bench", *PLANT_DELAY_CHANNELS) and args.rig != "own":
        if args.rig == "variant":
            parser.error(f"--rig variant: the {args.plant} plant has no variant rig, its own only")
        args.rig = "own"
    out = Path(args.out) if args.plant == "ep_bench" else Path(args.out) / args.plant
    rigs = ("own", "variant") if args.rig == "both" else (args.rig,)
    result_json: dict = {"plant": args.plant, "recording_s": args.duration}
    for rig in rigs:
        figures = run_rig(rig, out / rig, args.cases, args.duration, args.seed, plant_config)
        # (a figure with no case to average, e.g. pairs when none was drawn: null, not NaN)
        result_json.update({f"{rig}_{k}": ((round(float(figures[k]), 1) if np.isfinite(figures[k]) else None)
                                           if isinstance(figures[k], float) else figures[k])
                            for k in ("n_cases", "top1_accuracy_pct", "exact_set_pct", "two_effect_accuracy_pct",
                                      "false_positives_no_effect", "median_shrink_named_right_pct")})
        result_json[f"{rig}_median_case_wall_s"] = round(float(np.median([r["wall_s"] for r in figures["cases"]])), 2)
    if args.speed_duration > 0:
        speed_dir = out / "speed"
        speed_key = out / "key" / "speed_key.json"
        speed_key.parent.mkdir(parents=True, exist_ok=True)
        # one hidden effect, so that the forward selection for a second one runs too
        hidden = "volumetric_loss" if args.plant == "ep_bench" else hidden_types(load_yaml(plant_config))[0]
        speed_case = [{"case": "speed", "effects": {hidden: 1.3}, "noise_relative_std": 0.001,
                       "scenario_seed": args.seed + 1000, "noise_seed": args.seed + 1001}]
        generate(speed_dir, 1, args.speed_duration, args.seed + 1000, plant_config, key_path=speed_key,
                 progress=False, cases=speed_case, variant="variant" in rigs)
        csv_path = next((speed_dir / "recordings").glob("*.csv"))
        result = diagnose(csv_path, plant_config, effects=[], progress=False)
        n_candidates = len(result.ranking) - 1
        print(f"\nspeed: {args.speed_duration:g} s recording at 1 kHz from the {rigs[-1]} rig (hidden {hidden}, "
              f"named: {', '.join(result.outcome['named']) or 'nothing'}), {n_candidates} candidates + "
              f"recalibration: {result.wall_s:.1f} s on {os.cpu_count()} cores (target <= 30 s)")
        result_json.update(speed_recording_s=args.speed_duration, speed_candidates=n_candidates,
                           speed_wall_s=round(result.wall_s, 1))
    print(json.dumps(result_json))
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
