# Pressure-control scenario for the controller node (times in s, SI units).
# Each phase holds its values for duration_s; the last phase holds until stopped.
phases:
  - {duration_s: 4.0, pressure_setpoint: 8.0e6,  load_valve_opening: 0.4, drive_speed_setpoint: 157.08}
  - {duration_s: 3.0, pressure_setpoint: 8.0e6,  load_valve_opening: 0.3, drive_speed_setpoint: 157.08}
  - {duration_s: 3.0, pressure_setpoint: 1.0e7,  load_valve_opening: 0.3, drive_speed_setpoint: 157.08}
