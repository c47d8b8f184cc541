# Another bench of the same design: the values the paper does not give are not the ones
# config/gear_pair.yaml assumes (both gear bodies on 10 mm shafts, lighter shafts and
# couplings, half the backlash). Nothing is hidden: a healthy run to calibrate on
# (gear-bench calibrate, docs/diagnosis.md). The plant's values are the scenario's answer
# key; the analysis never reads them.
scenario:
  description: another bench of the design (shaft radii 10 mm, inertias 2.43e-4 / 4.20e-4 kg m^2, backlash 50 um), healthy pair, 600 rpm at 5 then 10 N m
  plant:
    model: ../models/paper.yaml
    overrides:
      gear_pair.pinion.shaft_radius_m: 0.010
      gear_pair.wheel.shaft_radius_m: 0.010
      gear_pair.pinion.moment_of_inertia_kg_m2: 2.43e-4
      gear_pair.wheel.moment_of_inertia_kg_m2: 4.20e-4
      gear_pair.design_backlash_m: 5.0e-5
  operating_points:
    - {pinion_speed_rpm: 600.0, input_torque_nm: 5.0, duration_s: 5.0}
    - {pinion_speed_rpm: 600.0, input_torque_nm: 10.0, duration_s: 4.0}
