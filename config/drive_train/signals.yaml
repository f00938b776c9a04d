# The signal table of seed 002's drive train (hydraulics_sim/plants/drive_train/plant.py):
# two EP units coupled by the high-pressure volume, the engine on the primary, the vehicle
# on the secondary. Its rig has nine sensors, the command it applied, and four commands,
# on the CAN frames of config/drive_train/rig.dbc. SI units only; "1" marks a dimensionless
# signal. Index 1: the primary unit (engine side), 2: the secondary (vehicle side).
topics:
  sensors: /hydraulics/sensors
  command: /hydraulics/command
  setpoint: /hydraulics/setpoint
  arm: /hydraulics/arm          # std_msgs/String "arm" | "disarm", from the controller only
  reset: /hydraulics/reset      # std_msgs/Empty: clears a latched fault (then a new arm request is needed)
signals:
  # --- sensors --------------------------------------------------------------
  - {name: high_pressure,        direction: sensor, unit: Pa,    min: -1.0e5, max: 4.5e7, description: the coupling volume's pressure (450 bar transducer), can: RIG_SENSORS_1.high_pressure}
  - {name: swash_angle_1,        direction: sensor, unit: rad,   min: -0.4,   max: 0.4,   description: primary swash angle (LVDT), can: RIG_SENSORS_1.swash_angle_1}
  - {name: swash_angle_2,        direction: sensor, unit: rad,   min: -0.4,   max: 0.4,   description: secondary swash angle (over centre; < 0 motoring), can: RIG_SENSORS_1.swash_angle_2}
  - {name: control_pressure_1,   direction: sensor, unit: Pa,    min: -1.0e5, max: 4.5e7, description: primary pushing-cylinder pressure, can: RIG_SENSORS_2.control_pressure_1}
  - {name: control_pressure_2,   direction: sensor, unit: Pa,    min: -1.0e5, max: 4.5e7, description: secondary pushing-cylinder pressure, can: RIG_SENSORS_2.control_pressure_2}
  - {name: primary_shaft_speed,  direction: sensor, unit: rad/s, min: -400.0, max: 400.0, description: engine-side shaft speed, can: RIG_SENSORS_2.primary_shaft_speed}
  - {name: secondary_shaft_speed, direction: sensor, unit: rad/s, min: -400.0, max: 400.0, description: vehicle-side shaft speed (through the differential), can: RIG_SENSORS_3.secondary_shaft_speed}
  - {name: coil_current_1,       direction: sensor, unit: A,     min: -3.0,   max: 3.0,   description: primary EP valve coil current, can: RIG_SENSORS_3.coil_current_1}
  - {name: coil_current_2,       direction: sensor, unit: A,     min: -3.0,   max: 3.0,   description: secondary EP valve coil current (bipolar), can: RIG_SENSORS_3.coil_current_2}
  # --- the command the plant side applied in the step of each sample (see config/ep_bench/signals.yaml)
  - {name: applied_valve_voltage_1, direction: sensor, unit: V, min: -24.0, max: 24.0, description: primary valve voltage applied in the step (0 in the safe state), can: RIG_SENSORS_4.applied_valve_voltage_1}
  - {name: applied_valve_voltage_2, direction: sensor, unit: V, min: -24.0, max: 24.0, description: secondary valve voltage applied in the step, can: RIG_SENSORS_4.applied_valve_voltage_2}
  - {name: applied_engine_torque_request, direction: sensor, unit: N*m, min: -100.0, max: 400.0, description: engine torque request applied in the step, can: RIG_SENSORS_4.applied_engine_torque_request}
  - {name: applied_enable,       direction: sensor, unit: "1",   min: 0.0,    max: 1.0,   description: enable applied in the step (0 while disarmed), can: RIG_SENSORS_4.applied_enable}
  # --- the rig's own clock (the bridge unwraps the sensor frames' counter; not a CAN signal of its own)
  - {name: rig_cycle,            direction: sensor, unit: "1",   min: 0.0,    max: 1.0e12, description: the rig's cycle count since the bridge's first sample (the rig's own clock)}
  # --- commands -------------------------------------------------------------
  - {name: valve_voltage_1,      direction: command, unit: V,   min: -24.0, max: 24.0,  safe: 0.0, description: primary EP valve voltage (safe - no current, the plate at its spring's small neutral stroke), can: HOST_COMMAND.valve_voltage_1}
  - {name: valve_voltage_2,      direction: command, unit: V,   min: -24.0, max: 24.0,  safe: 0.0, description: secondary EP valve voltage (safe - centred, no torque at the wheels), can: HOST_COMMAND.valve_voltage_2}
  - {name: engine_torque_request, direction: command, unit: N*m, min: -100.0, max: 400.0, safe: 0.0, description: the torque-controlled engine's request (seed 002 (17); below 0 its drag with the fuel off, an engine brake; safe - none), can: HOST_COMMAND.engine_torque_request}
  - {name: enable,               direction: command, unit: "1", min: 0.0,   max: 1.0,   safe: 0.0, description: rig enable (1 = run), can: HOST_COMMAND.enable}
