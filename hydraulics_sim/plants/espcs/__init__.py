"""The ESPCS of seed 001 (Yan et al., Processes 2022, 10, 786): a PMSM servo motor
driving a fixed-displacement pump on a single-rod cylinder with accumulator
(``model.py``; the measured maps of its Appendix A in ``maps.py``). Its rig has its own
signal table and CAN protocol (``config/espcs/``)."""

# the plant's config files (config/): its signal table, its CAN protocol, its default bench file
SIGNALS = "espcs/signals.yaml"
DBC = "espcs/rig.dbc"
BENCH = "espcs/bench.yaml"
# its identification scenario, (duration [s], dt [s], seed) -> (T, command_names) (open_loop_node)
SCENARIO = "hydraulics_sim.plants.espcs.scenarios:identification"
# its gap diagnosis (hydraulics_sim.diagnosis.model.DiagnosisModel)
DIAGNOSIS = "hydraulics_sim.plants.espcs.diagnosis:ESPCSDiagnosis"
