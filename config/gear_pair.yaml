# The steel-POM gear pair of Xiong et al. (Nonlinear Dyn. 2024), Table 1 as
# reconstructed in shared/seeds/README.md. ONE source of truth for gear
# parameters: every node, CLI command and test loads this file (or a copy
# a user edits). Every key names its unit. "ASSUMED" marks values the paper
# does not give; docs/assumptions.md explains each choice.
gear_pair:
  pinion:                       # driving gear, 45# steel
    teeth: 21                   # z1 [-], fixed by fm = 210 Hz at 600 rpm
    material: steel
    shaft_radius_m: 0.010       # ASSUMED r_int (gear-body term, Eq. 18); prior x0.7-1.3 (calibrate)
    moment_of_inertia_kg_m2: 3.0e-4   # ASSUMED: gear + shaft + coupling half; prior x0.7-1.3
  wheel:                        # driven gear, POM
    teeth: 37                   # z2 [-]
    material: pom
    shaft_radius_m: 0.0142      # CALIBRATED r_int: least squares to Table 5 (paper-check --calibrate, docs/validation.md); prior x0.7-1.3 on a bench
    moment_of_inertia_kg_m2: 6.0e-4   # ASSUMED: gear + shaft + coupling half; prior x0.7-1.3
  module_m: 0.003
  face_width_m: 0.020
  pressure_angle_deg: 20.0
  addendum_coefficient: 1.0     # h_a* [-]
  dedendum_coefficient: 1.25    # h_f* = h_a* + c* [-] (tip clearance c* = 0.25)
  design_backlash_m: 1.0e-4     # ASSUMED b: circumferential backlash on the line of action; prior x0.5-2
  damping_ratio: 0.3            # xi [-], paper section 4.1; prior x0.6-1.6 on a bench (calibrate)
  static_transmission_error_m: 0.0  # ASSUMED amplitude E of e(t) at the mesh order

materials:
  steel:
    youngs_modulus_pa: 206.0e9
    poisson_ratio: 0.3
    density_kg_m3: 7850.0
    thermal_expansion_1_k: 11.5e-6   # ASSUMED (45# steel)
    # E(T) constant for steel
  pom:
    # E(T) = modulus_at_0c_pa + modulus_slope_pa_per_k * T[degC]   (Eq. 2)
    modulus_at_0c_pa: 3.494e9       # prior x0.8-1.2 with the slope (pom_modulus_scale, calibrate)
    modulus_slope_pa_per_k: -0.0246e9
    poisson_ratio: 0.385
    density_kg_m3: 1410.0
    thermal_expansion_1_k: 110.0e-6  # ASSUMED (POM homopolymer)

temperature:                    # VDI 2736 root temperature, Eq. 1
  ambient_c: 20.0
  friction_coefficient: 0.2     # mu, dry running
  loss_factor_hv: 0.1494        # H_V [-]
  heat_transfer_k_fu: 900.0     # k_theta,Fu [K (m/s)^0.75 mm^1.75 / W]
  housing_resistance_k_m2_w: 0.0  # R_lambda,G
  housing_area_m2: 1.0          # A_G (irrelevant while R_lambda,G = 0)
  relative_contact_time: 1.0    # E_D [-]
  max_root_temperature_c: 100.0 # ASSUMED: POM service limit; refused above (Eq. 2 range)
  # Eq. 1 uses the POM wheel's z (the text's "z = 3" is an extraction error).
