"""Seed 002 whole: the hydrostatic drive train of a serial hydraulic hybrid, two EP axial
piston units coupled by a high-pressure volume (Zeman, Kemmetmueller, Kugi,
IFAC-PapersOnLine 48-1, 2015, sec. 2.2 and 3, equations (16)-(18)); issue 28.

- ``layout.py``: the state, input and parameter vectors, every slot named with its unit;
- ``model.py``: the numba right-hand side and outputs; each unit is the EP bench's own
  (:func:`hydraulics_sim.plants.ep_bench.model.unit_part`, detailed or reduced);
- ``train.py``: a drive-train file (``config/drive_train/train.yaml``) -> the units' and
  the train's parameters, and ``simulate`` (Radau with the limit stops as events).

- ``solver.py``: the compiled Rosenbrock-W solver (the EP bench's method);
- ``plant.py``: the step-by-step adapter the sim node and the virtual rig run;
- ``scenarios.py``: the open-loop drive cycle and the identification scenario.

- ``diagnosis.py``: the plant as the gap diagnosis sees it (each unit's effects apart).

Not yet (issue 28): a variant rig for its blinded-benchmark cases (its own rig's are scored).
"""

# the plant's config files (config/): its signal table, its CAN protocol, its default bench file
SIGNALS = "drive_train/signals.yaml"
DBC = "drive_train/rig.dbc"
BENCH = "drive_train/train.yaml"
# its identification scenario, (duration [s], dt [s], seed) -> (T, command_names) (open_loop_node)
SCENARIO = "hydraulics_sim.plants.drive_train.scenarios:identification"
# its gap diagnosis (hydraulics_sim.diagnosis.model.DiagnosisModel)
DIAGNOSIS = "hydraulics_sim.plants.drive_train.diagnosis:DriveTrainDiagnosis"
