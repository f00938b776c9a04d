# Parameters of the sim node: ./hil run sim_node --ros-args --params-file config/sim_node.yaml
/**:
  ros__parameters:
    plant: ep_bench                 # a name from hydraulics_sim.plants.PLANTS
    plant_config: ""                # empty: the plant's own (ep_bench/bench.yaml; fixed_pump_line: fixed_pump_line/bench.yaml)
    rate_hz: 1000.0                 # plant step and sensor publishing rate
    lockstep: false                 # true: one step per command, /clock published
    command_timeout_s: 0.1          # no good command for this long -> safe state
    diagnostics_period_s: 1.0
