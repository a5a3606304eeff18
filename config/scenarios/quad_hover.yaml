# Hover at 1.5 m in still air, controller on the true state (seed: "悬停时应无漂移").
scenario:
  name: quad_hover
  duration_s: 10.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: hover
  start_m: [0.0, 0.0, 1.5]
  duration_s: 10.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
estimator:
  enabled: false
