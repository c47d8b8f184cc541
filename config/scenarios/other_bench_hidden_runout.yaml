# The bench of other_bench.yaml, its pinion now running eccentric (12 um runout): the
# demo calibrates on the healthy run, then has to find this from the bag.
scenario:
  description: other_bench.yaml with a hidden pinion runout (12 um), 600 rpm at 5 then 10 N m
  plant:
    model: ../models/paper.yaml
    overrides:
      gear_pair.pinion.shaft_radius_m: 0.010
      gear_pair.wheel.shaft_radius_m: 0.010
      gear_pair.pinion.moment_of_inertia_kg_m2: 2.43e-4
      gear_pair.wheel.moment_of_inertia_kg_m2: 4.20e-4
      gear_pair.design_backlash_m: 5.0e-5
    hidden_effects:
      pinion_runout: {eccentricity_m: 1.2e-5, phase_rad: 0.7}
  operating_points:
    - {pinion_speed_rpm: 600.0, input_torque_nm: 5.0, duration_s: 5.0}
    - {pinion_speed_rpm: 600.0, input_torque_nm: 10.0, duration_s: 4.0}
