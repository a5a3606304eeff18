# The turbine seed's fault-injection case: a bolted three-phase short circuit at the DFIG stator terminals at
# t = 5.2 s for 0.1 s, NREL 5-MW at rated power (13 m/s steady), averaged DFIG + converter + grid model.
# Recorded: DC-link voltage (v_dc_v), rotor current (i_rotor_pu), crowbar action, and the protection table:
# the crowbar fires on the rotor over-current (~1.3 ms), the stator differential relay opens the breaker
# 23 ms after the fault (one-cycle Fourier measurement 20 ms + 3 ms trip logic; seed: 23 ms model, 24.3 ms
# measured). See docs/faults.md "Grid and converter faults".
scenario:
  name: turbine_fault_stator_short
  kind: time
  duration_s: 8.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: averaged
  aero_model: table
wind:
  model: steady
  speed_m_s: 13.0
faults:
  - kind: stator_short_circuit
    start_s: 5.2
    duration_s: 0.1
    impedance_pu: 0.0
