# The seed's disturbance test: hover, then a 0.5 m/s wind step (lateral, +y, and 0.5 m/s gust
# downward component absent). Pass: altitude error < 0.3 m and roll oscillation < 5 deg after the step.
scenario:
  name: quad_wind_step
  duration_s: 10.0
  seed: 1
  disturbance_time_s: 2.0
  pass_z_error_m: 0.3
  pass_roll_oscillation_deg: 5.0
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: hover
  start_m: [0.0, 0.0, 1.5]
  duration_s: 10.0
wind:
  model: step
  velocity_m_s: [0.0, 0.5, 0.0]
  step_time_s: 2.0
controller:
  file: ../controllers/cascade.yaml
estimator:
  enabled: true
