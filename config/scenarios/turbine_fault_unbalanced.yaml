# Unbalanced grid fault: a single-phase-to-ground fault on phase a (50 % retained, Bollen type B, zero
# sequence blocked by the three-wire stator) at t = 5 s for 0.5 s, NREL 5-MW at rated power. The negative
# sequence (1 - V)/3 = 0.17 pu of the source gives a negative-sequence stator current and a 100 Hz (2x grid
# frequency) ripple of the electromagnetic torque and of the DC-link voltage. See docs/faults.md.
scenario:
  name: turbine_fault_unbalanced
  kind: time
  duration_s: 8.0
  turbine_file: ../turbines/nrel5mw/turbine.yaml
  electrical: averaged
  aero_model: table
wind:
  model: steady
  speed_m_s: 13.0
faults:
  - kind: single_phase_ground_dip
    start_s: 5.0
    duration_s: 0.5
    phase: a
    retained_pu: 0.5
