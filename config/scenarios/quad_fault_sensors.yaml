# Issue 9: sensor faults one after another in hover at 2 m (GPS jump, IMU bias step, magnetometer
# interference, barometer freeze during a climb) and a gust; no failsafe acts on these (docs/faults.md).
scenario:
  name: quad_fault_sensors
  duration_s: 30.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: step
  start_m: [0.0, 0.0, 2.0]
  end_m: [0.0, 0.0, 3.0]
  step_time_s: 22.0
  transition_s: 2.0
  duration_s: 30.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
  overrides:
    failsafe: {enabled: true}
estimator:
  enabled: true
faults:
  - {kind: gps_jump, start_s: 3.0, duration_s: 4.0, offset_enu_m: [3.0, 0.0, 0.0]}
  - {kind: imu_bias_step, start_s: 9.0, duration_s: 4.0, gyro_bias_rad_s: [0.0, 0.0, 0.05]}
  - {kind: mag_interference, start_s: 14.0, duration_s: 6.0, field_ut: [0.0, 15.0, 0.0]}
  - {kind: baro_freeze, start_s: 21.0, duration_s: 6.0}
