# Default scenario of the main job (./hil demo): the EP pump bench at 1500 rpm,
# valve-voltage steps (displacement) and load-valve steps (pressure). Each phase
# holds its command for duration_s. Values in SI units (V, rad/s, 1).
plant: ep_bench
plant_config: bench_ep.yaml
phases:
  - {name: idle,             duration_s: 1.0, valve_voltage: 2.0,  drive_speed_setpoint: 157.08, load_valve_opening: 0.5,  directional_valve: 0.0, enable: 1.0}
  - {name: 40 % stroke,      duration_s: 1.5, valve_voltage: 5.0,  drive_speed_setpoint: 157.08, load_valve_opening: 0.5,  directional_valve: 0.0, enable: 1.0}
  - {name: 70 % stroke,      duration_s: 1.5, valve_voltage: 8.5,  drive_speed_setpoint: 157.08, load_valve_opening: 0.5,  directional_valve: 0.0, enable: 1.0}
  - {name: load up,          duration_s: 1.5, valve_voltage: 8.5,  drive_speed_setpoint: 157.08, load_valve_opening: 0.3,  directional_valve: 0.0, enable: 1.0}
  - {name: full stroke,      duration_s: 1.5, valve_voltage: 14.0, drive_speed_setpoint: 157.08, load_valve_opening: 0.6,  directional_valve: 0.0, enable: 1.0}
  - {name: cylinder out,     duration_s: 1.5, valve_voltage: 8.5,  drive_speed_setpoint: 157.08, load_valve_opening: 0.5,  directional_valve: 0.5, enable: 1.0}
  - {name: disabled,         duration_s: 1.0, valve_voltage: 8.5,  drive_speed_setpoint: 157.08, load_valve_opening: 0.5,  directional_valve: 0.0, enable: 0.0}
