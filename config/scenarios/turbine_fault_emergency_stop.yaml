# NREL 5-MW at rated power (13 m/s steady): the safety chain opens at t = 5 s. The supervisor feathers all
# blades at the safety rate (8 deg/s, the NREL 5-MW pitch rate limit), opens the generator breaker and
# applies the high-speed-shaft brake (28 116.2 N·m over 0.6 s, the NREL 5-MW ServoDyn values).
scenario:
  name: turbine_fault_emergency_stop
  kind: time
  duration_s: 60.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: ideal
  aero_model: table
wind:
  model: steady
  speed_m_s: 13.0
faults:
  - kind: emergency_stop
    start_s: 5.0
