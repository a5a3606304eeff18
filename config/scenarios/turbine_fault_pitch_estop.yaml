# NREL 5-MW at rated power (13 m/s steady): blade 1's pitch drive runs away towards fine pitch at 4 deg/s from
# t = 1 s; the pitch guard stops the turbine (normal stop on the other blades), then the safety chain opens at
# t = 2.5 s (emergency stop: safety-rate feathering, breaker, HSS brake). Short, for the batch-vs-graph check.
scenario:
  name: turbine_fault_pitch_estop
  kind: time
  duration_s: 4.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: ideal
  aero_model: table
wind:
  model: steady
  speed_m_s: 13.0
faults:
  - kind: pitch_runaway
    start_s: 1.0
    blade: 1
    direction: fine
    rate_deg_s: 4.0
  - kind: emergency_stop
    start_s: 2.5
