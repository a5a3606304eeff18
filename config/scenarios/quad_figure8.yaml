# Figure-8 (lemniscate of Gerono, 3 m x 1.5 m, 8 s per lap), sensors and estimator in the loop.
scenario:
  name: quad_figure8
  duration_s: 20.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: figure8
  size_x_m: 3.0
  size_y_m: 1.5
  period_s: 8.0
  altitude_m: 1.5
  laps: 2.0
  ramp_s: 2.0
  retime: false
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
estimator:
  enabled: true
