# The signal table: the single source for topic fields, CSV/bag columns and
# (later) the CAN mapping. SI units only; "1" marks a dimensionless signal.
# direction: sensor = rig/sim -> host, command = host -> rig/sim.
# Each sensor/command message is one sensor_msgs/JointState whose `name` lists
# signal names and `position` holds their values in the units below.
# can: MESSAGE.signal in config/ep_bench/rig.dbc (same name, same SI unit, scaling there).
topics:
  sensors: /hydraulics/sensors
  command: /hydraulics/command
  setpoint: /hydraulics/setpoint
  arm: /hydraulics/arm          # std_msgs/String "arm" | "disarm", from the controller only
  reset: /hydraulics/reset      # std_msgs/Empty: clears a latched fault (then a new arm request is needed)
signals:
  # --- sensors --------------------------------------------------------------
  - {name: pump_pressure,      direction: sensor,  unit: Pa,      min: -1.0e5, max: 4.5e7,  description: pump outlet / line pressure, can: RIG_SENSORS_1.pump_pressure}
  - {name: control_pressure,   direction: sensor,  unit: Pa,      min: -1.0e5, max: 4.5e7,  description: pushing (control) cylinder pressure of the displacement system, can: RIG_SENSORS_1.control_pressure}
  - {name: swash_angle,        direction: sensor,  unit: rad,     min: -0.40,  max: 0.40,   description: swash plate angle, can: RIG_SENSORS_1.swash_angle}
  - {name: coil_current,       direction: sensor,  unit: A,       min: -3.0,   max: 3.0,    description: "effective solenoid current i = i1 - i2 of the two magnets (seed 002 (11)); +-24 V over 10 ohm", can: RIG_SENSORS_2.coil_current}
  - {name: spool_position,     direction: sensor,  unit: m,       min: -0.01,  max: 0.01,   description: control valve spool position, can: RIG_SENSORS_2.spool_position}
  - {name: drive_speed,        direction: sensor,  unit: rad/s,   min: -400.0, max: 400.0,  description: pump shaft speed, can: RIG_SENSORS_2.drive_speed}
  - {name: drive_torque,       direction: sensor,  unit: N*m,     min: -500.0, max: 500.0,  description: pump shaft torque, can: RIG_SENSORS_3.drive_torque}
  - {name: pump_flow,          direction: sensor,  unit: m^3/s,   min: -2.0e-3, max: 2.0e-3, description: pump delivered flow, can: RIG_SENSORS_3.pump_flow}
  - {name: load_flow,          direction: sensor,  unit: m^3/s,   min: -2.0e-3, max: 2.0e-3, description: flow through the load valve, can: RIG_SENSORS_3.load_flow}
  - {name: cylinder_position,  direction: sensor,  unit: m,       min: -0.01,  max: 1.0,    description: cylinder rod position, can: RIG_SENSORS_4.cylinder_position}
  - {name: cylinder_pressure_a, direction: sensor, unit: Pa,      min: -1.0e5, max: 4.5e7,  description: cylinder cap-side chamber pressure, can: RIG_SENSORS_4.cylinder_pressure_a}
  - {name: cylinder_pressure_b, direction: sensor, unit: Pa,      min: -1.0e5, max: 4.5e7,  description: cylinder rod-side chamber pressure, can: RIG_SENSORS_4.cylinder_pressure_b}
  # --- the command the plant side applied in the step of each sample (sim node: the
  # gate's decision, amplifier dither included; the rig: RIG_SENSORS_5, its amplifier's
  # voltage, its enable and the directional valve; a rig without such an
  # echo leaves the can mapping out).
  # The gap diagnosis replays these where a recording has them.
  - {name: applied_valve_voltage, direction: sensor, unit: V,     min: -24.0,  max: 24.0,   description: valve voltage applied in the step (dither included), can: RIG_SENSORS_5.applied_valve_voltage}
  - {name: applied_drive_speed_setpoint, direction: sensor, unit: rad/s, min: 0.0, max: 320.0, description: drive speed set point applied in the step}
  - {name: applied_load_valve_opening, direction: sensor, unit: "1", min: 0.0, max: 1.0,  description: load valve opening applied in the step}
  - {name: applied_directional_valve, direction: sensor, unit: "1", min: -1.0,  max: 1.0,  description: directional valve command applied in the step, can: RIG_SENSORS_5.applied_directional_valve}
  - {name: applied_enable,     direction: sensor,  unit: "1",     min: 0.0,    max: 1.0,    description: enable applied in the step (0 while disarmed), can: RIG_SENSORS_5.applied_enable}
  # --- the rig's cycle count: the bridge unwraps its sensor frames' 4-bit counter (no CAN
  # signal of its own); the diagnosis puts a rig recording on it, and finds the cycles a bag lacks
  - {name: rig_cycle,          direction: sensor,  unit: "1",     min: 0.0,    max: 1.0e12, description: the rig's cycle count since the bridge's first sample (the rig's own clock)}
  # --- commands -------------------------------------------------------------
  - {name: valve_voltage,      direction: command, unit: V,       min: -24.0,  max: 24.0,   safe: 0.0,   description: "EP control valve effective solenoid voltage u = u1 - u2 (seed 002 (11)); 0 = minimum displacement", can: HOST_COMMAND.valve_voltage}
  - {name: drive_speed_setpoint, direction: command, unit: rad/s, min: 0.0,    max: 320.0,  safe: 157.08, description: prime mover speed set point, can: HOST_COMMAND.drive_speed_setpoint}
  - {name: load_valve_opening, direction: command, unit: "1",     min: 0.0,    max: 1.0,    safe: 1.0,   description: proportional load (throttle) valve opening, can: HOST_COMMAND.load_valve_opening}
  - {name: directional_valve,  direction: command, unit: "1",     min: -1.0,   max: 1.0,    safe: 0.0,   description: directional valve to the cylinder, -1 retract .. 1 extend, can: HOST_COMMAND.directional_valve}
  - {name: enable,             direction: command, unit: "1",     min: 0.0,    max: 1.0,    safe: 0.0,   description: rig enable (1 = run), can: HOST_COMMAND.enable}
