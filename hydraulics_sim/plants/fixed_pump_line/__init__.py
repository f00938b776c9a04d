"""A fixed-displacement pump on a line volume with a throttle and a relief valve
(``plant.py``): the smallest plant. Its rig has its own signal table and CAN protocol
(``config/fixed_pump_line/``)."""

# the plant's config files (config/): its signal table, its CAN protocol, its default bench file
SIGNALS = "fixed_pump_line/signals.yaml"
DBC = "fixed_pump_line/rig.dbc"
BENCH = "fixed_pump_line/bench.yaml"
# its identification scenario, (duration [s], dt [s], seed) -> (T, command_names) (open_loop_node)
SCENARIO = "hydraulics_sim.plants.fixed_pump_line.scenarios:identification"
# its gap diagnosis (hydraulics_sim.diagnosis.model.DiagnosisModel)
DIAGNOSIS = "hydraulics_sim.plants.fixed_pump_line.diagnosis:FixedPumpLineDiagnosis"
