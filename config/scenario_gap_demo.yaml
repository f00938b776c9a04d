# Scenario of the main job's gap demo (./hil demo): 24 s of pressure control in
# blocks of 4 s that alternate in character, so that the diagnosis' training
# blocks (0, 2, 4: set-point and load steps at constant drive speed, the cylinder
# stroked out and back at directional-valve opening 0.5) and held-out blocks
# (1, 3, 5: other pressures, the cylinder moving at 0.3 both ways, speed changes)
# see different excitation. Both must excite what an effect changes: with the
# cylinder still in every training block, an effect of the chambers (entrained
# air) showed no gap there (0.03 % of range vs 0.85 % held out), its fit landed
# anywhere between 1.0 and 1.4 x the true magnitude, and the held-out shrink
# varied from 43 to 100 % with the noise draw. Times in s, SI units.
phases:
  # block 0 (training)
  - {duration_s: 1.0, pressure_setpoint: 6.0e6,  load_valve_opening: 0.45, drive_speed_setpoint: 157.08, directional_valve: 0.0}
  - {duration_s: 1.0, pressure_setpoint: 1.2e7,  load_valve_opening: 0.30, drive_speed_setpoint: 157.08, directional_valve: 0.5}
  - {duration_s: 1.0, pressure_setpoint: 1.2e7,  load_valve_opening: 0.30, drive_speed_setpoint: 157.08, directional_valve: 0.0}
  - {duration_s: 1.0, pressure_setpoint: 1.2e7,  load_valve_opening: 0.30, drive_speed_setpoint: 157.08, directional_valve: -0.5}
  # block 1 (held out)
  - {duration_s: 1.0, pressure_setpoint: 9.0e6,  load_valve_opening: 0.40, drive_speed_setpoint: 140.0,  directional_valve: 0.3}
  - {duration_s: 1.0, pressure_setpoint: 9.0e6,  load_valve_opening: 0.40, drive_speed_setpoint: 140.0,  directional_valve: -0.3}
  - {duration_s: 2.0, pressure_setpoint: 1.5e7,  load_valve_opening: 0.35, drive_speed_setpoint: 175.0,  directional_valve: 0.0}
  # block 2 (training)
  - {duration_s: 1.0, pressure_setpoint: 1.8e7,  load_valve_opening: 0.25, drive_speed_setpoint: 157.08, directional_valve: 0.0}
  - {duration_s: 1.5, pressure_setpoint: 8.0e6,  load_valve_opening: 0.50, drive_speed_setpoint: 157.08, directional_valve: 0.5}
  - {duration_s: 1.5, pressure_setpoint: 8.0e6,  load_valve_opening: 0.50, drive_speed_setpoint: 157.08, directional_valve: -0.5}
  # block 3 (held out)
  - {duration_s: 1.0, pressure_setpoint: 1.1e7,  load_valve_opening: 0.35, drive_speed_setpoint: 170.0,  directional_valve: -0.3}
  - {duration_s: 1.0, pressure_setpoint: 1.1e7,  load_valve_opening: 0.35, drive_speed_setpoint: 170.0,  directional_valve: 0.3}
  - {duration_s: 2.0, pressure_setpoint: 5.0e6,  load_valve_opening: 0.55, drive_speed_setpoint: 145.0,  directional_valve: 0.0}
  # block 4 (training)
  - {duration_s: 2.0, pressure_setpoint: 1.4e7,  load_valve_opening: 0.30, drive_speed_setpoint: 157.08, directional_valve: 0.0}
  - {duration_s: 1.0, pressure_setpoint: 7.0e6,  load_valve_opening: 0.40, drive_speed_setpoint: 157.08, directional_valve: -0.5}
  - {duration_s: 1.0, pressure_setpoint: 7.0e6,  load_valve_opening: 0.40, drive_speed_setpoint: 157.08, directional_valve: 0.5}
  # block 5 (held out)
  - {duration_s: 1.0, pressure_setpoint: 1.6e7,  load_valve_opening: 0.30, drive_speed_setpoint: 150.0,  directional_valve: 0.3}
  - {duration_s: 1.0, pressure_setpoint: 1.6e7,  load_valve_opening: 0.30, drive_speed_setpoint: 150.0,  directional_valve: -0.3}
  - {duration_s: 4.0, pressure_setpoint: 1.0e7,  load_valve_opening: 0.40, drive_speed_setpoint: 157.08, directional_valve: 0.0}
