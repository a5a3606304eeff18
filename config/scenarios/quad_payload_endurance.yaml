# Seed payload (1.8 kg spray pump, CG 5 cm forward) hovering until the battery reaches its reserve.
scenario:
  name: quad_payload_endurance
  duration_s: 3600.0
  seed: 1
  stop_at_battery_reserve: true
  log_rate_hz: 10.0
vehicle:
  file: ../vehicles/f450_pump.yaml
trajectory:
  preset: hover
  start_m: [0.0, 0.0, 2.0]
  duration_s: 3600.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
estimator:
  enabled: false
