# NREL 5-MW in 10 minutes of IEC 61400-1 Kaimal turbulence (class B, NTM) at 15 m/s mean.
scenario:
  name: turbine_turbulent
  kind: time
  duration_s: 600.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: ideal
  aero_model: table
  record_every: 2              # 50 Hz output
wind:
  model: kaimal
  speed_m_s: 15.0
  turbulence_class: B
  seed: 7
  dt_s: 0.05
  scale_to_sigma: true
