# The signal table of seed 000's excavator (hydraulics_sim/plants/excavator/plant.py): the
# load-sensing pump with its flow and pressure compensators, the valve block's three
# pressure-compensated sections, and the boom, arm and bucket cylinders on the front. Its
# rig has twelve sensors, the command it applied, and four commands (the operator's
# joystick signals as section openings, and the enable), on the CAN frames of
# config/excavator/rig.dbc. SI units only; "1" marks a dimensionless signal. Chamber a: the
# piston side (extends the rod), b: the rod side.
topics:
  sensors: /hydraulics/sensors
  command: /hydraulics/command
  setpoint: /hydraulics/setpoint
  arm: /hydraulics/arm          # std_msgs/String "arm" | "disarm", from the controller only
  reset: /hydraulics/reset      # std_msgs/Empty: clears a latched fault (then a new arm request is needed)
signals:
  # --- sensors --------------------------------------------------------------
  - {name: pump_pressure,       direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: pump outlet pressure P_S (0-400 bar transducer as on the seed's rig; the frame carries -2..448 bar), can: RIG_SENSORS_1.pump_pressure}
  - {name: ls_pressure,         direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: load-sensing pressure P_LS at the FC (the shuttle network's highest open port), can: RIG_SENSORS_1.ls_pressure}
  - {name: boom_pressure_a,     direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: boom cylinders' piston-side pressure, can: RIG_SENSORS_1.boom_pressure_a}
  - {name: boom_pressure_b,     direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: boom cylinders' rod-side pressure, can: RIG_SENSORS_1.boom_pressure_b}
  - {name: arm_pressure_a,      direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: arm cylinder's piston-side pressure, can: RIG_SENSORS_2.arm_pressure_a}
  - {name: arm_pressure_b,      direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: arm cylinder's rod-side pressure, can: RIG_SENSORS_2.arm_pressure_b}
  - {name: bucket_pressure_a,   direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: bucket cylinder's piston-side pressure, can: RIG_SENSORS_2.bucket_pressure_a}
  - {name: bucket_pressure_b,   direction: sensor, unit: Pa,  min: -2.0e5, max: 4.4845e7, description: bucket cylinder's rod-side pressure, can: RIG_SENSORS_2.bucket_pressure_b}
  - {name: swash_angle,         direction: sensor, unit: rad, min: 0.0,    max: 0.4095,   description: the pump's swash angle (LVDT on the swash plate as on the seed's rig), can: RIG_SENSORS_3.swash_angle}
  - {name: boom_rod_position,   direction: sensor, unit: m,   min: 0.0,    max: 1.638,    description: boom cylinder stroke from fully retracted (linear transducer), can: RIG_SENSORS_3.boom_rod_position}
  - {name: arm_rod_position,    direction: sensor, unit: m,   min: 0.0,    max: 1.638,    description: arm cylinder stroke from fully retracted, can: RIG_SENSORS_3.arm_rod_position}
  - {name: bucket_rod_position, direction: sensor, unit: m,   min: 0.0,    max: 1.638,    description: bucket cylinder stroke from fully retracted, can: RIG_SENSORS_3.bucket_rod_position}
  # --- the command the plant side applied in the step of each sample (see config/ep_bench/signals.yaml)
  - {name: applied_boom_valve,   direction: sensor, unit: "1", min: -1.0, max: 1.0, description: boom section opening applied in the step (0 while disarmed), can: RIG_SENSORS_4.applied_boom_valve}
  - {name: applied_arm_valve,    direction: sensor, unit: "1", min: -1.0, max: 1.0, description: arm section opening applied in the step, can: RIG_SENSORS_4.applied_arm_valve}
  - {name: applied_bucket_valve, direction: sensor, unit: "1", min: -1.0, max: 1.0, description: bucket section opening applied in the step, can: RIG_SENSORS_4.applied_bucket_valve}
  - {name: applied_enable,       direction: sensor, unit: "1", min: 0.0,  max: 1.0, description: enable applied in the step (0 while disarmed), can: RIG_SENSORS_4.applied_enable}
  # --- the rig's own clock (the bridge unwraps the sensor frames' counter; not a CAN signal of its own)
  - {name: rig_cycle,            direction: sensor, unit: "1", min: 0.0,  max: 1.0e12, description: the rig's cycle count since the bridge's first sample (the rig's own clock)}
  # --- commands: the joystick signals as section openings (-1 fully retract .. +1 fully extend)
  - {name: boom_valve,   direction: command, unit: "1", min: -1.0, max: 1.0, safe: 0.0, description: boom section opening (+ raises the boom; safe - closed, the closed centre holds the front), can: HOST_COMMAND.boom_valve}
  - {name: arm_valve,    direction: command, unit: "1", min: -1.0, max: 1.0, safe: 0.0, description: arm section opening (+ extends the arm cylinder, the arm in), can: HOST_COMMAND.arm_valve}
  - {name: bucket_valve, direction: command, unit: "1", min: -1.0, max: 1.0, safe: 0.0, description: bucket section opening (+ curls the bucket in), can: HOST_COMMAND.bucket_valve}
  - {name: enable,       direction: command, unit: "1", min: 0.0,  max: 1.0, safe: 0.0, description: rig enable (1 = run; 0 - every section closed, the pump at standby), can: HOST_COMMAND.enable}
