# Default scenario of the main job (./hil demo): load-valve steps on the
# fixed_pump_line bench at 1500 rpm. Each phase holds its command for duration_s.
plant_config: bench_fixed_pump.yaml
phases:
  - {name: full opening,   duration_s: 1.5, drive_speed_setpoint: 157.08, load_valve_opening: 1.0,  enable: 1.0}
  - {name: half opening,   duration_s: 1.5, drive_speed_setpoint: 157.08, load_valve_opening: 0.5,  enable: 1.0}
  - {name: throttled,      duration_s: 1.5, drive_speed_setpoint: 157.08, load_valve_opening: 0.35, enable: 1.0}
  - {name: valve shut,     duration_s: 1.5, drive_speed_setpoint: 157.08, load_valve_opening: 0.0,  enable: 1.0}
  - {name: half speed,     duration_s: 1.5, drive_speed_setpoint: 78.54,  load_valve_opening: 0.5,  enable: 1.0}
  - {name: disabled,       duration_s: 1.5, drive_speed_setpoint: 157.08, load_valve_opening: 1.0,  enable: 0.0}
