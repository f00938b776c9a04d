# The drive train's wheel-torque scenario for the controller node and the lockstep HIL
# (bench_config:=drive_train/train.yaml signals:=drive_train/signals.yaml): the benchmark's
# driver cycle (hydraulics_app/benchmarks/drive_train.py) as held phases [N m at the wheels].
phases:
  - {duration_s: 2.0, wheel_torque_setpoint: 0.0}      # the engine starts
  - {duration_s: 5.0, wheel_torque_setpoint: 700.0}    # accelerate: the secondary motors
  - {duration_s: 4.0, wheel_torque_setpoint: 200.0}    # cruise
  - {duration_s: 3.0, wheel_torque_setpoint: -500.0}   # brake: the secondary pumps
  - {duration_s: 2.0, wheel_torque_setpoint: 0.0}      # roll
