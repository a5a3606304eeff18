# Over-speed, after IEC 61400-1 design load case 2.3 (extreme operating gust with loss of the electrical
# network): the NREL 5-MW at rated wind (11.4 m/s) meets an EOG starting at t = 5 s and loses its generator
# load at t = 8 s, on the gust's rise (the air-gap torque drops to zero, as when the converter stops
# regulating without a trip signal). Unprotected, the generator reaches 1.22 x rated (this model); the
# supervisor's over-speed guard (1.15 x 1173.7 rpm held 0.1 s) makes an emergency stop: feather at 8 deg/s,
# breaker open, HSS brake.
scenario:
  name: turbine_fault_overspeed
  kind: time
  duration_s: 60.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: ideal
  aero_model: table
wind:
  model: eog
  speed_m_s: 11.4
  t_start_s: 5.0
faults:
  - kind: overspeed
    start_s: 8.0
    torque_factor: 0.0
