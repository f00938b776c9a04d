"""The EP bench of seed 002: an electro-proportionally controlled axial piston pump on a
throttle bench (detailed and reduced-order models).

- ``layout.py``: the state, input and parameter vectors, every slot named with its unit;
- ``model.py``: the numba right-hand side and outputs, each term citing its seed equation;
- ``bench.py``: a bench file (``config/ep_bench/bench.yaml``) -> parameter vector; ``simulate``,
  ``simulate_batch`` and the Radau reference ``reference_simulate``;
- ``plant.py``: the step-by-step adapter the sim node and the virtual rig run;
- ``diagnosis.py``: the plant as the gap diagnosis sees it.
"""

# the plant's config files (config/): its signal table, its CAN protocol, its default bench file
SIGNALS = "ep_bench/signals.yaml"
DBC = "ep_bench/rig.dbc"
BENCH = "ep_bench/bench.yaml"
# its identification scenario, (duration [s], dt [s], seed) -> (T, command_names) (open_loop_node)
SCENARIO = "hydraulics_sim.plants.ep_bench.scenarios:identification"
# its gap diagnosis (hydraulics_sim.diagnosis.model.DiagnosisModel)
DIAGNOSIS = "hydraulics_sim.plants.ep_bench.diagnosis:EPBenchDiagnosis"
