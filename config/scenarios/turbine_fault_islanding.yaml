# Loss of mains (islanding) at t = 5 s, NREL 5-MW at rated power, 0.5 pu resistive local load left on the
# turbine terminals: the rotor-current control keeps ~1 pu of power flowing into a 2 pu resistance, the
# terminal voltage rises towards 1.4 pu and the over-voltage relay (1.2 pu, 0.1 s) trips the turbine
# (requirement: within 2 s, IEC 62116 / IEEE 1547). See docs/faults.md.
scenario:
  name: turbine_fault_islanding
  kind: time
  duration_s: 8.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: averaged
  aero_model: table
wind:
  model: steady
  speed_m_s: 13.0
faults:
  - kind: islanding
    start_s: 5.0
    local_load_pu: 0.5
