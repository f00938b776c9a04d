# The signal table of the ESPCS, the servo pump control system of seed 001
# (hydraulics_sim/plants/espcs/plant.py): its rig has seven sensors, the command it
# applied, and two commands, on the CAN frames of config/espcs/rig.dbc. SI units only;
# "1" marks a dimensionless signal.
topics:
  sensors: /hydraulics/sensors
  command: /hydraulics/command
  setpoint: /hydraulics/setpoint
  arm: /hydraulics/arm          # std_msgs/String "arm" | "disarm", from the controller only
  reset: /hydraulics/reset      # std_msgs/Empty: clears a latched fault (then a new arm request is needed)
signals:
  # --- sensors --------------------------------------------------------------
  - {name: motor_speed,         direction: sensor,  unit: rad/s, min: -330.0, max: 330.0,  description: servo motor speed from its encoder, can: RIG_SENSORS_1.motor_speed}
  - {name: pump_pressure_a,     direction: sensor,  unit: Pa,    min: -1.0e5, max: 2.5e7,  description: pump port A (to the rodless chamber), 250 bar transducer, can: RIG_SENSORS_1.pump_pressure_a}
  - {name: pump_pressure_b,     direction: sensor,  unit: Pa,    min: -1.0e5, max: 2.5e7,  description: pump port B (from the rod side), can: RIG_SENSORS_1.pump_pressure_b}
  - {name: motor_current,       direction: sensor,  unit: A,     min: -40.0,  max: 40.0,   description: q-axis (torque) current reported by the servo drive, can: RIG_SENSORS_2.motor_current}
  - {name: cylinder_pressure_1, direction: sensor,  unit: Pa,    min: -1.0e5, max: 2.5e7,  description: rodless chamber pressure (the controlled pressure), can: RIG_SENSORS_2.cylinder_pressure_1}
  - {name: cylinder_pressure_2, direction: sensor,  unit: Pa,    min: -1.0e5, max: 2.5e7,  description: rod-side chamber pressure, can: RIG_SENSORS_2.cylinder_pressure_2}
  - {name: cylinder_position,   direction: sensor,  unit: m,     min: 0.0,    max: 0.2,    description: piston position from the displacement sensor, can: RIG_SENSORS_3.cylinder_position}
  # --- the command the plant side applied in the step of each sample (see config/ep_bench/signals.yaml)
  - {name: applied_motor_speed_setpoint, direction: sensor, unit: rad/s, min: -314.0, max: 314.0, description: speed set point the drive was given in the step, can: RIG_SENSORS_3.applied_motor_speed_setpoint}
  - {name: applied_enable,      direction: sensor,  unit: "1",   min: 0.0,    max: 1.0,    description: enable applied in the step (0 while disarmed - safe torque off), can: RIG_SENSORS_3.applied_enable}
  # --- the rig's own clock (the bridge unwraps the sensor frames' counter; not a CAN signal of its own)
  - {name: rig_cycle,           direction: sensor,  unit: "1",   min: 0.0,    max: 1.0e12, description: the rig's cycle count since the bridge's first sample (the rig's own clock)}
  # --- commands -------------------------------------------------------------
  - {name: motor_speed_setpoint, direction: command, unit: rad/s, min: -314.0, max: 314.0, safe: 0.0, description: servo drive speed set point (3000 rpm either way), can: HOST_COMMAND.motor_speed_setpoint}
  - {name: enable,              direction: command, unit: "1",   min: 0.0,    max: 1.0,    safe: 0.0, description: drive enable (0 - safe torque off - the load pushes the oil back through the pump and the pressure falls), can: HOST_COMMAND.enable}
