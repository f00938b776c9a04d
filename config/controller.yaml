# Controller node: ./hil run controller_node --ros-args --params-file config/controller.yaml
/**:
  ros__parameters:
    mode: pressure              # pressure (outer + inner loop) or angle (inner loop only)
    controller: model           # model (model-based) or pid (baseline)
    rate_hz: 1000.0             # command rate
    bench_config: ep_bench/bench.yaml # nominal unit parameters for the model-based parts
    scenario: ""                # scenario file (set points, load steps); "" = set points from the topic only
    sensor_timeout_s: 0.02      # no valid sensor message for this long -> safe state (a host that stalls processes for longer needs more: README)
    diagnostics_period_s: 1.0
    # set-point limits
    pressure_min_pa: 0.0
    pressure_max_pa: 3.0e7
    alpha_min: 0.0
    alpha_max: 1.0
    # dither on the valve voltage (seed 002: always on against spool friction)
    dither_amplitude_v: 5.0
    dither_frequency_hz: 100.0
    # inner (angle) loop, model-based
    angle_bandwidth_rad_s: 20.0
    angle_integral_gain: 3.0
    angle_setpoint_rate: 20.0
    # inner (angle) loop, PID
    angle_kp: 1.0
    angle_ki: 100.0
    # outer (pressure) loop
    # model-based: flow feed-forward at the target + PI on the departure from a reference
    # model of the line (hydraulics_ctrl/pressure.py); gains tuned on the test fixture of
    # test/test_controllers.py over 10 sensor-noise draws (issue 4 notes). kp 4e-8 -> 1e-7
    # once the solver resolved the spool's stick-slip (issue 3): the plate then hunted by
    # +-0.3 bar at 100 bar under the slower correction (band max 0.30 -> 0.16 bar)
    pressure_kp: 1.0e-7
    pressure_ki: 2.0e-7
    pressure_plate_bandwidth_rad_s: 12.0   # the inner loop's effective bandwidth (design 20 rad/s)
    pressure_setpoint_rate_pa_s: 1.0e9     # no limit in effect: the reference model shapes the approach
    # PID baseline
    pressure_pid_kp: 2.0e-8
    pressure_pid_ki: 1.0e-6
    # pump flow loss map q = c0 + c_p p + c_pw p omega [m^3/s], identified from a
    # calibration run on the bench (test/test_controllers.py::flow_loss_from_calibration)
    flow_loss_c0: 1.09e-7
    flow_loss_c_p: 1.68e-12
    flow_loss_c_pw: 0.0
    # drive and load commands when no scenario gives them
    drive_speed_setpoint: 157.08
    load_valve_opening: 0.4
