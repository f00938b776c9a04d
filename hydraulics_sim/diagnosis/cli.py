"""``./hil run diagnose RECORDING [options]``: the gap diagnosis from the command line.

    ./hil run diagnose rig.csv --plant-config ep_bench/bench.yaml --out report/
    ./hil run diagnose runs/rig1 --effects flow_forces,valve_deadband   # a bag, the sim's effects
    ./hil run diagnose line.csv --plant-config fixed_pump_line/bench.yaml   # another plant (its bench file names it)

Prints the headline (where, which effect, how far the gap shrank) and writes
``report.html`` and ``summary.json`` into ``--out``. Exit 0 on a diagnosis
(whatever it found), 2 on a recording or configuration it cannot work with.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from hydraulics_hil.paths import ConfigError
from hydraulics_sim.diagnosis.pipeline import FIT_HORIZON_S
from hydraulics_sim.diagnosis.recording import DiagnosisError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="diagnose", description=__doc__.splitlines()[0])
    parser.add_argument("recording", help="CSV from bag_to_csv, or a rosbag2 bag directory")
    parser.add_argument("--plant-config", default="ep_bench/bench.yaml", help="the sim's bench file (its `plant` key names the plant; default ep_bench)")
    parser.add_argument("--effects", default=None,
                        help="comma-separated effects the sim has on (default: the bench file's enabled_effects)")
    parser.add_argument("--candidates", default=None, help="comma-separated candidate effects (default: all; those the sim has on are refit)")
    parser.add_argument("--block", type=float, default=4.0, help="training / held-out block length [s]")
    parser.add_argument("--time-base", default="stamps", choices=("stamps", "index"),
                        help="index: each row is one rig cycle (host stamps jitter)")
    parser.add_argument("--out", default="diagnosis_report", help="directory for report.html and summary.json")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--partial", action="store_true",
                        help="a damaged bag: diagnose its intact messages (what is left out is in the notes)")
    parser.add_argument("--fit-horizon", type=float, default=FIT_HORIZON_S,
                        help=f"the fits train on the training blocks of the first this many seconds [s] (default "
                             f"{FIT_HORIZON_S:g}; 0: all of them, slower on a long recording); the held-out blocks "
                             f"all judge")
    args = parser.parse_args(argv)
    if args.fit_horizon < 0 or not np.isfinite(args.fit_horizon):
        parser.error(f"--fit-horizon must be a finite number of seconds >= 0, got {args.fit_horizon}")
    from hydraulics_sim.diagnosis import diagnose

    def split(text):
        return None if text is None else [e for e in text.split(",") if e]
    from hydraulics_hil.csvio import unwritable
    problem = unwritable(args.out, directory=True)   # before the run: a report it cannot write loses the run
    if problem:
        print(f"diagnose: cannot write the report to {args.out}: {problem}", file=sys.stderr)
        return 2
    try:
        result = diagnose(args.recording, args.plant_config, effects=split(args.effects),
                          candidates=split(args.candidates), block_s=args.block, progress=not args.no_progress,
                          time_base=args.time_base, partial=args.partial, fit_horizon_s=args.fit_horizon or None)
    except (DiagnosisError, ConfigError) as error:
        print(f"diagnose: {error}", file=sys.stderr)
        return 2
    path = result.write_report(args.out)
    print(result.headline())
    print(f"report: {path}  (JSON: {path.with_name('summary.json')}); {result.wall_s:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
