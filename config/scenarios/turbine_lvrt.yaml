# Low-voltage ride-through with the full turbine at rated power: 20 % retained voltage for
# 625 ms at the point of connection, averaged DFIG + converter + grid model.
scenario:
  name: turbine_lvrt
  kind: time
  duration_s: 10.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: averaged
  aero_model: table
wind:
  model: steady
  speed_m_s: 13.0              # above rated: 5 MW before the dip
grid:
  dip_enabled: true
  dip_retained_pu: 0.2
  dip_start_s: 2.0
  dip_duration_s: 0.625
  dip_recovery_s: 0.0
