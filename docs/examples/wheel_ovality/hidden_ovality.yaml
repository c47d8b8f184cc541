# The bench of healthy.yaml with an oval moulded POM wheel (20 um two-lobed pitch deviation):
# an effect the catalogue lacks, loaded by the plant from the user file below.
scenario:
  description: the bench of healthy.yaml, its wheel out of round, 600 rpm at 5 then 10 N m
  plant:
    model: ../../../config/models/paper.yaml
    effect_files: [../effects/wheel_ovality.py]
    overrides:
      gear_pair.pinion.shaft_radius_m: 0.011
      gear_pair.wheel.shaft_radius_m: 0.0125
      gear_pair.pinion.moment_of_inertia_kg_m2: 2.6e-4
      gear_pair.wheel.moment_of_inertia_kg_m2: 4.5e-4
      gear_pair.design_backlash_m: 8.0e-5
    hidden_effects:
      wheel_ovality: {amplitude_m: 2.0e-5, phase_rad: 0.8}
  operating_points:
    - {pinion_speed_rpm: 600.0, input_torque_nm: 5.0, duration_s: 4.0}
    - {pinion_speed_rpm: 600.0, input_torque_nm: 10.0, duration_s: 4.0}
