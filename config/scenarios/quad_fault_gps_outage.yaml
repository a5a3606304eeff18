# Issue 9: a 10 s GPS outage in hover at 2 m; the failsafe holds on the dead-reckoned estimate and resumes when
# fixes return; the protection table states the drift against its dead-reckoning bound (docs/faults.md).
scenario:
  name: quad_fault_gps_outage
  duration_s: 20.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: hover
  start_m: [0.0, 0.0, 2.0]
  duration_s: 20.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
  overrides:
    failsafe: {enabled: true}
estimator:
  enabled: true
faults:
  - {kind: gps_outage, start_s: 5.0, duration_s: 10.0}
