# Issue 9: one propeller loses 30 % of its thrust and drag torque in hover at 3 m; the failsafe detects the
# throttle asymmetry and lands (docs/faults.md, "Quadrotor").
scenario:
  name: quad_fault_motor
  duration_s: 14.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: hover
  start_m: [0.0, 0.0, 3.0]
  duration_s: 14.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
  overrides:
    failsafe: {enabled: true}
estimator:
  enabled: true
faults:
  - {kind: motor_loss, start_s: 3.0, rotor: 0, thrust_factor: 0.7, torque_factor: 0.7}
