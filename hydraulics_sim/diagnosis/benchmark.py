"""``./hil bench diagnosis``: the blinded benchmark of the gap diagnosis.

1. The generator (:mod:`hydraulics_can.rig_recordings`) records cases from the
   virtual rig with hidden effects and writes the answer key to its own file.
2. The diagnosis sees only each recording and the nominal sim configuration
   (no effects on); its JSON summaries go to ``diagnoses/``.
3. The scorer (:func:`score`) reads the summaries and the key: top-1 accuracy,
   false positives on the no-effect cases, two-effect accuracy, held-out gap
   shrink where the effect was named right. Then one 60 s recording is timed
   with every candidate.

    ./hil bench diagnosis [--cases 30] [--duration 24] [--out runs/blinded]
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

NO_EFFECT_VERDICTS = ("no_gap", "unexplained")


def score(diagnoses_dir: str | Path, key_path: str | Path) -> dict:
    """Compare the diagnoses' summaries with the answer key."""
    key = json.loads(Path(key_path).read_text())
    rows = []
    for case in key["cases"]:
        summary = json.loads((Path(diagnoses_dir) / f"{case['case']}.json").read_text())
        hidden = sorted(case["effects"])
        named = summary["outcome"]["named"] if summary["outcome"]["verdict"] not in NO_EFFECT_VERDICTS else []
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
            "two_effect_accuracy_pct": 100 * np.mean([r["all_right"] for r in two]) if two else float("nan"),
            "two_effect_top1_pct": 100 * np.mean([r["top1_right"] for r in two]) if two else float("nan"),
            "n_two_effect": len(two),
            "median_shrink_named_right_pct": float(np.median([r["shrink_pct"] for r in right])) if right else float("nan")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench diagnosis", description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=30)
    parser.add_argument("--duration", type=float, default=24.0, help="seconds per recording")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", default="runs/blinded")
    parser.add_argument("--speed-duration", type=float, default=60.0, help="length of the timed recording [s] (0: skip)")
    args = parser.parse_args(argv)
    from hydraulics_can.rig_recordings import generate
    from hydraulics_sim.diagnosis import diagnose

    out = Path(args.out)
    key = out / "key" / "answer_key.json"        # the diagnosis below is never given this path
    key.parent.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    generate(out, args.cases, args.duration, args.seed, key_path=key)
    generated = time.monotonic() - started
    diag_dir = out / "diagnoses"
    diag_dir.mkdir(exist_ok=True)
    recordings = sorted((out / "recordings").glob("*.csv"))
    for i, csv_path in enumerate(recordings):
        result = diagnose(csv_path, "bench_ep.yaml", effects=[], progress=False)
        (diag_dir / f"{csv_path.stem}.json").write_text(json.dumps(result.summary(), default=float))
        print(f"[{i + 1}/{len(recordings)}] {csv_path.stem}: {result.outcome['verdict']:<11} "
              f"{','.join(result.outcome['named']) or '-':<40} {result.wall_s:5.1f} s", flush=True)
    figures = score(diag_dir, key)
    print(f"\nblinded benchmark: {figures['n_cases']} recordings of {args.duration:g} s from the virtual rig, "
          f"{figures['n_effect_types']} effect types hidden (generation {generated:.0f} s)\n")
    print(f"{'case':<16} {'hidden (x configured magnitude)':<46} {'named':<36} {'shrink %':>8}")
    for r in figures["cases"]:
        hidden = ", ".join(f"{k} x{v:.2f}" for k, v in r["magnitudes"].items()) or "none"
        mark = "ok" if (r["all_right"] if r["hidden"] else not r["named"]) else ("top1" if r["top1_right"] else "WRONG")
        shrink = f"{r['shrink_pct']:.0f}" if r["shrink_pct"] is not None else "-"
        print(f"{r['case']:<16} {hidden:<46} {', '.join(r['named']) or '-':<36} {shrink:>8}  {mark}")
    print(f"\ntop-1 accuracy (cases with a hidden effect)   {figures['top1_accuracy_pct']:.1f} %   (target >= 90 %)")
    print(f"false positives on no-effect cases            {figures['false_positives_no_effect']} of "
          f"{figures['n_no_effect']}   (target 0)")
    print(f"two-effect cases: both named                  {figures['two_effect_accuracy_pct']:.1f} % "
          f"(top-1 right {figures['two_effect_top1_pct']:.1f} %) of {figures['n_two_effect']}")
    print(f"median held-out gap shrink, named right       {figures['median_shrink_named_right_pct']:.1f} %   (target >= 80 %)")
    result_json = {"n_cases": figures["n_cases"], "n_effect_types": figures["n_effect_types"],
                   "recording_s": args.duration, "top1_accuracy_pct": round(figures["top1_accuracy_pct"], 1),
                   "false_positives_no_effect": figures["false_positives_no_effect"],
                   "two_effect_accuracy_pct": round(figures["two_effect_accuracy_pct"], 1),
                   "median_shrink_named_right_pct": round(figures["median_shrink_named_right_pct"], 1),
                   "median_case_wall_s": round(float(np.median([r["wall_s"] for r in figures["cases"]])), 2)}
    if args.speed_duration > 0:
        speed_dir = out / "speed"
        speed_key = out / "key" / "speed_key.json"
        # one hidden effect, so that the forward selection for a second one runs too
        speed_case = [{"case": "speed", "effects": {"volumetric_loss": 1.3}, "noise_relative_std": 0.001,
                       "scenario_seed": args.seed + 1000, "noise_seed": args.seed + 1001}]
        generate(speed_dir, 1, args.speed_duration, args.seed + 1000, key_path=speed_key, progress=False,
                 cases=speed_case)
        csv_path = next((speed_dir / "recordings").glob("*.csv"))
        result = diagnose(csv_path, "bench_ep.yaml", effects=[], progress=False)
        n_candidates = len(result.ranking) - 1
        print(f"speed: {args.speed_duration:g} s recording at 1 kHz (hidden volumetric_loss, named: "
              f"{', '.join(result.outcome['named']) or 'nothing'}), {n_candidates} effect candidates + recalibration: "
              f"{result.wall_s:.1f} s on {os.cpu_count()} cores (target <= 60 s for 10 candidates)")
        result_json.update(speed_recording_s=args.speed_duration, speed_candidates=n_candidates,
                           speed_wall_s=round(result.wall_s, 1))
    (out / "score.json").write_text(json.dumps(figures, indent=1, default=float))
    print(json.dumps(result_json))
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
