# Pressure-control scenario of the servo pump (ESPCS) for the controller node: the rodless
# chamber's pressure set point, 1 MPa at rest to 3, 6, 8 and 4 MPa (times in s, SI units).
# Each phase holds its values for duration_s; the last phase holds until stopped.
phases:
  - {duration_s: 3.0, pressure_setpoint: 3.0e6}
  - {duration_s: 3.0, pressure_setpoint: 6.0e6}
  - {duration_s: 3.0, pressure_setpoint: 8.0e6}
  - {duration_s: 3.0, pressure_setpoint: 4.0e6}
