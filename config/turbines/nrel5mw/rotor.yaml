# NREL 5-MW reference rotor, steady BEM + unsteady aerodynamics (flightwind_ros.turbine.bem ROTOR_SCHEMA).
# Geometry: Jonkman et al. 2009, NREL/TP-500-38060, Table 2-1 and the AeroDyn v14 file shipped here.
# Polars: AeroDyn 15 AirfoilInfo files (same tables as CCBlade's set, plus Beddoes-Leishman constants).
# Paths are relative to this file. See README.md for provenance and licences.
/**:
  ros__parameters:
    blade_file: NRELOffshrBsline5MW_Onshore_AeroDyn.dat   # 17 AeroDyn v14 stations
    airfoil_files:                                        # NFoil order 1..8
      - airfoils_ad15/Cylinder1.dat
      - airfoils_ad15/Cylinder2.dat
      - airfoils_ad15/DU40_A17.dat
      - airfoils_ad15/DU35_A17.dat
      - airfoils_ad15/DU30_A17.dat
      - airfoils_ad15/DU25_A17.dat
      - airfoils_ad15/DU21_A17.dat
      - airfoils_ad15/NACA64_A17.dat
    polar_smoothing: ccblade      # CCBlade smoothing spline (s=0.1 Cl, 0.001 Cd); or linear
    hub_radius_m: 1.5
    tip_radius_m: 63.0
    blades: 3
    precone_deg: 2.5              # upwind
    tilt_deg: -5.0                # CCBlade/ElastoDyn sign: -5 = shaft tilted 5 deg nose-up
    hub_height_m: 90.0
    rho_kg_m3: 1.225
    mu_pa_s: 1.81206e-5
    shear_exponent: 0.2
    sectors: 8
    tip_loss: true
    hub_loss: true
    wake_rotation: true
    drag_in_induction: true
    high_induction: true          # Buhl correction
    integration: trapezoid        # CCBlade: trapezoid, zero load at hub and tip
    tolerance_rad: 1.0e-10
    max_iterations: 100
    unsteady:
      dynamic_inflow: true        # Oye two-time-constant filter on induced velocity
      dynamic_stall: oye          # oye | none
      oye_k: 0.6
      stall_time_factor: 4.0      # tau = 4 c / W (Hansen 2008)
      torque_filter_hz: 10.0      # seed: 10 Hz low-pass on aero torque; 0 = off
      torque_filter_order: 2      # seed: second-order Butterworth
