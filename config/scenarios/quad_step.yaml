# Set-point step of 1 m in x and 1 m in z at t = 1 s (rise time, overshoot, settling per axis).
scenario:
  name: quad_step
  duration_s: 8.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: step
  start_m: [0.0, 0.0, 1.5]
  end_m: [1.0, 0.0, 2.5]
  step_time_s: 1.0
  transition_s: 0.0          # ideal set-point step (no feed-forward)
  duration_s: 8.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
estimator:
  enabled: false
