# The servo pump's (ESPCS) gap-demo scenario (./hil demo --plant espcs): the rodless
# chamber's pressure set point over the working range, 1 MPa at rest to 2-8 MPa, 3 s a
# level (times in s, SI units); the last phase holds until stopped.
phases:
  - {duration_s: 3.0, pressure_setpoint: 3.0e6}
  - {duration_s: 3.0, pressure_setpoint: 6.0e6}
  - {duration_s: 3.0, pressure_setpoint: 2.0e6}
  - {duration_s: 3.0, pressure_setpoint: 8.0e6}
  - {duration_s: 3.0, pressure_setpoint: 5.0e6}
  - {duration_s: 3.0, pressure_setpoint: 7.0e6}
  - {duration_s: 3.0, pressure_setpoint: 2.5e6}
  - {duration_s: 3.0, pressure_setpoint: 4.5e6}
