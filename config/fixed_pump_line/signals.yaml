# The signal table of the fixed pump line (hydraulics_sim/plants/fixed_pump_line/plant.py):
# its rig has four sensors and three commands, on the CAN frames of
# config/fixed_pump_line/rig.dbc. SI units only; "1" marks a dimensionless signal.
topics:
  sensors: /hydraulics/sensors
  command: /hydraulics/command
  setpoint: /hydraulics/setpoint
  arm: /hydraulics/arm          # std_msgs/String "arm" | "disarm", from the controller only
  reset: /hydraulics/reset      # std_msgs/Empty: clears a latched fault (then a new arm request is needed)
signals:
  # --- sensors --------------------------------------------------------------
  - {name: pump_pressure,      direction: sensor,  unit: Pa,      min: -1.0e5, max: 4.5e7,  description: line pressure at the pump outlet, can: RIG_SENSORS_1.pump_pressure}
  - {name: drive_speed,        direction: sensor,  unit: rad/s,   min: -400.0, max: 400.0,  description: pump shaft speed, can: RIG_SENSORS_1.drive_speed}
  - {name: pump_flow,          direction: sensor,  unit: m^3/s,   min: -2.0e-3, max: 2.0e-3, description: pump delivered flow, can: RIG_SENSORS_2.pump_flow}
  - {name: load_flow,          direction: sensor,  unit: m^3/s,   min: -2.0e-3, max: 2.0e-3, description: flow through the load (throttle) valve, can: RIG_SENSORS_2.load_flow}
  # --- the command the plant side applied in the step of each sample (see config/ep_bench/signals.yaml)
  - {name: applied_drive_speed_setpoint, direction: sensor, unit: rad/s, min: 0.0, max: 320.0, description: drive speed set point applied in the step}
  - {name: applied_load_valve_opening, direction: sensor, unit: "1", min: 0.0, max: 1.0,  description: load valve opening applied in the step}
  - {name: applied_enable,     direction: sensor,  unit: "1",     min: 0.0,    max: 1.0,    description: enable applied in the step (0 while disarmed)}
  # --- commands -------------------------------------------------------------
  - {name: drive_speed_setpoint, direction: command, unit: rad/s, min: 0.0,    max: 320.0,  safe: 0.0,   description: prime mover speed set point (safe - the pump stopped), can: HOST_COMMAND.drive_speed_setpoint}
  - {name: load_valve_opening, direction: command, unit: "1",     min: 0.0,    max: 1.0,    safe: 1.0,   description: proportional load (throttle) valve opening (safe - fully open), can: HOST_COMMAND.load_valve_opening}
  - {name: enable,             direction: command, unit: "1",     min: 0.0,    max: 1.0,    safe: 0.0,   description: rig enable (1 = run), can: HOST_COMMAND.enable}
