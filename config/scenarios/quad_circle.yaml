# Horizontal circle, R = 2 m at 2 m/s (centripetal 2 m/s^2), two laps with 2 s speed ramps.
scenario:
  name: quad_circle
  duration_s: 17.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: circle
  radius_m: 2.0
  speed_m_s: 2.0
  altitude_m: 1.5
  laps: 2.0
  ramp_s: 2.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
estimator:
  enabled: false
