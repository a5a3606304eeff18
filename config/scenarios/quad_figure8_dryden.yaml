# Figure-8 in a 5 m/s mean wind from the west with light Dryden turbulence (MIL-F-8785C, W20 = 15 kt).
scenario:
  name: quad_figure8_dryden
  duration_s: 20.0
  seed: 2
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
wind:
  model: dryden
  velocity_m_s: [5.0, 0.0, 0.0]
  w20_m_s: 7.7
controller:
  file: ../controllers/cascade.yaml
estimator:
  enabled: true
