"""Sim-to-real gap diagnosis: where the sim departs from a rig recording, which
unmodelled effect of the registry causes it, and how far the gap shrinks once it
is added, scored on held-out data with different excitation. No ROS imports.

    from hydraulics_sim.diagnosis import diagnose
    result = diagnose("rig.csv", "ep_bench/bench.yaml")      # or a rosbag2 bag directory
    result.headline()                                  # where / which / how far
    result.write_report("report/")                     # report.html + summary.json

Stages (one module each): :mod:`.recording` (load, check, prepare),
:mod:`.metrics` (noise floor, gap, alignment), :mod:`.where`, :mod:`.candidates`
(fits and ranking), :mod:`.pipeline` (the stages in order), :mod:`.report`; the
plant as the diagnosis sees it is a :class:`.model.DiagnosisModel`. The blinded
benchmark is ``hydraulics_app.benchmarks.diagnosis``.
"""
from hydraulics_sim.diagnosis.recording import DiagnosisError
from hydraulics_sim.diagnosis.pipeline import Diagnosis, diagnose

__all__ = ["Diagnosis", "DiagnosisError", "diagnose"]
