# Issue 9: several quadrotor faults in one short circle flight, for the graph-vs-batch check
# (graph_quad_faults.yaml; test_quad_faults.py): a gust, an IMU bias step, a GPS jump, a 20 % motor loss (the
# failsafe lands) and a link loss during the landing.
scenario:
  name: quad_fault_graph
  duration_s: 6.0
  seed: 1
vehicle:
  file: ../vehicles/f450.yaml
trajectory:
  preset: circle
  radius_m: 2.0
  speed_m_s: 2.0
  altitude_m: 2.0
  laps: 1.0
wind:
  model: none
controller:
  file: ../controllers/cascade.yaml
  overrides:
    failsafe: {enabled: true}
estimator:
  enabled: true
faults:
  - {kind: gust, start_s: 1.0, duration_s: 1.5, speed_m_s: 3.0, direction_enu: [0.0, 1.0, 0.0], rise_s: 0.3}
  - {kind: imu_bias_step, start_s: 1.5, accel_bias_m_s2: [0.1, 0.0, 0.0]}
  - {kind: gps_jump, start_s: 2.0, duration_s: 1.0, offset_enu_m: [1.0, 0.0, 0.0]}
  - {kind: motor_loss, start_s: 3.0, rotor: 1, thrust_factor: 0.8, torque_factor: 0.8}
  - {kind: link_loss, start_s: 4.0}
