# Setups for the launcher: ./hil launch SETUP [--bag DIR] [--interface I --channel C] [--duration S]
# {config} = the config directory, {bag} = the bag directory, {interface}/{channel} = the CAN bus,
# {scenario} = the controller's scenario file (--scenario, else the setup's scenario:), {rig_effects} = the virtual rig's effects (comma-separated),
# {plant_config} = the sim node's bench file (empty: the plant's own).
# start: the node and the line it says when the run begins; --duration counts from there. The
# sim's first step waits until its sensor topic's readers (start_subscribers: the recorder
# and the controller) have matched, at most start_wait_s, so the bag holds the whole run.
# Where a rig runs free (the hil setups), the controller takes no sample, commands the safe
# state and arms nothing until its command topic's readers (the bridge and the recorder) and
# its sensor topic's (itself and the recorder) have matched: the bag begins with the rig at rest.
setups:
  sim:
    description: sim node + controller + recorder (software in the loop)
    start: {node: sim_node, line: "first step:"}
    nodes:
      # the valve amplifier dithers in the plant, as on the rig (virtual_rig --dither 5): none from the controller
      - [sim_node, --ros-args, --params-file, "{config}/sim_node.yaml", -p, "dither_amplitude_v:=5.0", -p, "start_subscribers:=2"]
      # (sample_max_age_s:=0: a sim node that stalled past its catch-up stamps its plant
      # time, from then on behind the wall clock; a rig's samples carry the receive time)
      - [controller_node, --ros-args, --params-file, "{config}/controller.yaml", -p, "scenario:={scenario}", -p, "dither_amplitude_v:=0.0", -p, "sample_max_age_s:=0.0"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  fixed-pump:
    description: sim node of the fixed pump line + its 14 s open-loop identification scenario + recorder (run 16 s)
    start: {node: sim_node, line: "first step:"}
    nodes:
      - [sim_node, --ros-args, --params-file, "{config}/sim_node.yaml", -p, "plant:=fixed_pump_line", -p, "plant_config:=\"{plant_config}\"", -p, "authorised_controller:=/hydraulics_open_loop", -p, "start_subscribers:=2"]
      - [open_loop_node, --ros-args, -p, "plant:=fixed_pump_line", -p, "duration_s:=14.0"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  drive-train:
    description: sim node of seed 002's drive train (two EP units, engine, vehicle) + its 14 s open-loop identification scenario + recorder (run 16 s)
    start: {node: sim_node, line: "first step:"}
    nodes:
      - [sim_node, --ros-args, --params-file, "{config}/sim_node.yaml", -p, "plant:=drive_train", -p, "plant_config:=\"{plant_config}\"", -p, "authorised_controller:=/hydraulics_open_loop", -p, "start_subscribers:=2"]
      - [open_loop_node, --ros-args, -p, "plant:=drive_train", -p, "duration_s:=14.0"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  drive-train-control:
    description: sim node of seed 002's drive train + its wheel-torque controller (model-based; controller:=pid for the cascade) on drive_train/scenario_drive.yaml + recorder (run 16 s)
    start: {node: sim_node, line: "first step:"}
    scenario: drive_train/scenario_drive.yaml
    nodes:
      - [sim_node, --ros-args, --params-file, "{config}/sim_node.yaml", -p, "plant:=drive_train", -p, "plant_config:=\"{plant_config}\"", -p, "start_subscribers:=2"]
      - [controller_node, --ros-args, --params-file, "{config}/controller.yaml", -p, "bench_config:=drive_train/train.yaml", -p, "signals:=drive_train/signals.yaml", -p, "scenario:={scenario}", -p, "dither_amplitude_v:=0.0", -p, "sample_max_age_s:=0.0"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  excavator:
    description: sim node of seed 000's excavator (LS pump, valve block, boom/arm/bucket) + an operator's 14 s of joystick strokes on the command topic (its open-loop identification scenario) + recorder (run 16 s)
    start: {node: sim_node, line: "first step:"}
    nodes:
      - [sim_node, --ros-args, --params-file, "{config}/sim_node.yaml", -p, "plant:=excavator", -p, "plant_config:=\"{plant_config}\"", -p, "authorised_controller:=/hydraulics_open_loop", -p, "start_subscribers:=2"]
      - [open_loop_node, --ros-args, -p, "plant:=excavator", -p, "duration_s:=14.0"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  espcs:
    description: sim node of the servo pump (seed 001) + its pressure controller (compound control) + recorder (run 13 s)
    start: {node: sim_node, line: "first step:"}
    scenario: espcs/scenario_pressure.yaml      # the default of --scenario for this setup
    nodes:
      - [sim_node, --ros-args, --params-file, "{config}/sim_node.yaml", -p, "plant:=espcs", -p, "plant_config:=\"{plant_config}\"", -p, "start_subscribers:=2"]
      - [controller_node, --ros-args, --params-file, "{config}/controller.yaml", -p, "bench_config:=espcs/bench.yaml", -p, "signals:=espcs/signals.yaml", -p, "scenario:={scenario}", -p, "pressure_max_pa:=1.1e7", -p, "sample_max_age_s:=0.0"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  hil-virtual-espcs:
    description: the servo pump's virtual rig + CAN bridge on its DBC + its pressure controller + recorder (the HIL loop of seed 001 without hardware)
    scenario: espcs/scenario_pressure.yaml
    start: {node: controller_node, line: "control starts:"}
    nodes:
      - [virtual_rig, --plant, espcs, --interface, "{interface}", --channel, "{channel}"]
      - [can_bridge, --ros-args, -p, "interface:={interface}", -p, "channel:={channel}", -p, "cycle_window_s:=0.02", -p, "signals:=espcs/signals.yaml", -p, "dbc:=espcs/rig.dbc"]
      - [controller_node, --ros-args, --params-file, "{config}/controller.yaml", -p, "bench_config:=espcs/bench.yaml", -p, "signals:=espcs/signals.yaml", -p, "scenario:={scenario}", -p, "pressure_max_pa:=1.1e7", -p, "start_subscribers:=2", -p, "start_sensor_subscribers:=2", -p, "start_hold_s:=0.5"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  hil-virtual-drive-train:
    description: the drive train's virtual rig + CAN bridge on its DBC + its wheel-torque controller + recorder (the HIL loop of seed 002's drive train without hardware)
    scenario: drive_train/scenario_drive.yaml
    start: {node: controller_node, line: "control starts:"}
    nodes:
      - [virtual_rig, --plant, drive_train, --interface, "{interface}", --channel, "{channel}"]
      - [can_bridge, --ros-args, -p, "interface:={interface}", -p, "channel:={channel}", -p, "cycle_window_s:=0.02", -p, "signals:=drive_train/signals.yaml", -p, "dbc:=drive_train/rig.dbc"]
      - [controller_node, --ros-args, --params-file, "{config}/controller.yaml", -p, "bench_config:=drive_train/train.yaml", -p, "signals:=drive_train/signals.yaml", -p, "scenario:={scenario}", -p, "dither_amplitude_v:=0.0", -p, "start_subscribers:=2", -p, "start_sensor_subscribers:=2", -p, "start_hold_s:=0.5"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  hil-virtual:
    description: virtual rig + CAN bridge + controller + recorder (the whole HIL loop without hardware)
    start: {node: controller_node, line: "control starts:"}
    nodes:
      - [virtual_rig, --interface, "{interface}", --channel, "{channel}", --effects, "{rig_effects}"]
      # the virtual rig is a Python process: the three sends of a cycle can be preempted for ms
      # (a rig controller sends them within ~0.4 ms: the bridge's default window is 1 ms)
      - [can_bridge, --ros-args, -p, "interface:={interface}", -p, "channel:={channel}", -p, "cycle_window_s:=0.02"]
      - [controller_node, --ros-args, --params-file, "{config}/controller.yaml", -p, "scenario:={scenario}", -p, "dither_amplitude_v:=0.0", -p, "start_subscribers:=2", -p, "start_sensor_subscribers:=2"]
      - [recorder, --ros-args, -p, "output:={bag}"]
  hil:
    description: CAN bridge + controller + recorder, for a real rig on the given CAN channel
    start: {node: controller_node, line: "control starts:"}
    nodes:
      - [can_bridge, --ros-args, -p, "interface:={interface}", -p, "channel:={channel}"]
      - [controller_node, --ros-args, --params-file, "{config}/controller.yaml", -p, "scenario:={scenario}", -p, "start_subscribers:=2", -p, "start_sensor_subscribers:=2", -p, "start_hold_s:=0.5"]
      - [recorder, --ros-args, -p, "output:={bag}"]
