# A bench of the design with its own bench values (not config/gear_pair.yaml's), healthy:
# the run the tutorial of docs/effects.md calibrates on.
scenario:
  description: a bench of the design with its own shaft radii, inertias and backlash, healthy, 600 rpm at 5 then 10 N m
  plant:
    model: ../../../config/models/paper.yaml
    overrides:
      gear_pair.pinion.shaft_radius_m: 0.011
      gear_pair.wheel.shaft_radius_m: 0.0125
      gear_pair.pinion.moment_of_inertia_kg_m2: 2.6e-4
      gear_pair.wheel.moment_of_inertia_kg_m2: 4.5e-4
      gear_pair.design_backlash_m: 8.0e-5
  operating_points:
    - {pinion_speed_rpm: 600.0, input_torque_nm: 5.0, duration_s: 4.0}
    - {pinion_speed_rpm: 600.0, input_torque_nm: 10.0, duration_s: 4.0}
