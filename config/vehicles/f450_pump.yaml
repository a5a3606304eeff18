# F450 carrying the seed's agricultural spray pump: 1.8 kg, CG 0.05 m forward of the airframe CG.
# With the default 8 in props the F450 cannot lift it (thrust-to-weight 1.15 < 1.2), so this
# variant fits 10 x 4.5 in props (C_T = 0.10, C_P = 0.04 as in f450.yaml, D = 0.254 m).
/**:
  ros__parameters:
    name: f450_pump
    mass_kg: 1.2
    inertia_kg_m2: [0.02, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.04]
    rotors:
      positions_m: [0.159099, -0.159099, 0.04, -0.159099, 0.159099, 0.04,
                    0.159099, 0.159099, 0.04, -0.159099, -0.159099, 0.04]
      spin: [1, 1, -1, -1]
    prop:
      diameter_m: 0.254
      k1_n_s2: 1.2915e-5
      k2_n_s: 0.0
      kq_n_m_s2: 2.088e-7
      max_thrust_n: 16.0
    motor:
      kv_rpm_per_v: 920.0
      resistance_ohm: 0.15
      rotor_inertia_kg_m2: 4.5e-5      # 10 in prop (~3e-5) + bell
      no_load_current_a: 0.5
    battery:
      cells: 4
      capacity_ah: 5.0
      resistance_ohm: 0.03
    payload:
      mass_kg: 1.8                     # seed: pump 1.8 kg
      offset_m: [0.05, 0.0, 0.0]       # seed: CG offset 0.05 m (direction: forward, our choice)
    plant:
      dt_s: 0.001
