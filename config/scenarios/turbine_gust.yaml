# IEC 61400-1 extreme operating gust (class I-B) at rated wind on the NREL 5-MW.
scenario:
  name: turbine_gust
  kind: time
  duration_s: 60.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: ideal
  aero_model: table
wind:
  model: eog
  speed_m_s: 11.4
  t_start_s: 10.0
  turbine_class: I
  turbulence_class: B
  rotor_diameter_m: 126.0
  hub_height_m: 90.0
