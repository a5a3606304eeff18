# NREL 5-MW at rated wind in turbulence (Kaimal, IEC class B, 12 m/s mean): blade 2's pitch drive seizes at
# t = 20 s. The pitch controller keeps moving the other two blades, blade 2 falls behind its command; the
# supervisor's pitch guard (3 deg tracking error held 0.3 s) stops the turbine on the remaining blades
# (feather at 4 deg/s, generator torque ramped down, breaker, parking brake below 1 rpm).
scenario:
  name: turbine_fault_pitch_stuck
  kind: time
  duration_s: 90.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: ideal
  aero_model: table
wind:
  model: kaimal
  speed_m_s: 12.0
  turbulence_class: B
  seed: 3
  dt_s: 0.05
faults:
  - kind: pitch_stuck
    start_s: 20.0
    blade: 2
