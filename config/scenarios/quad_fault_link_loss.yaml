# Issue 9: the setpoint stream stops for good at 4 s on a 2 m circle; the failsafe holds after
# failsafe.link.timeout_s, lands after failsafe.link.hold_s and switches the motors off (docs/faults.md).
scenario:
  name: quad_fault_link_loss
  duration_s: 16.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: circle
  radius_m: 2.0
  speed_m_s: 2.0
  altitude_m: 2.0
  laps: 2.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
  overrides:
    failsafe: {enabled: true}
estimator:
  enabled: true
faults:
  - {kind: link_loss, start_s: 4.0}
