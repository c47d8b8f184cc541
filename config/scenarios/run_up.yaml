# A run-up at constant load (issue 19): the drive's setpoint sweeps 100 -> 800 rpm (the drive's speed
# limit) in 20 s at 5 N m input torque (the servo's 750 W allow 800 rpm at it), after 2 s at 100 rpm. The mesh harmonics sweep through the
# mesh mode (~1.3 kHz for the paper pair: its 5th-8th harmonics cross it between 470 and 760 rpm);
# `gear-bench orders BAG` draws the order map against speed. The plant is the paper's model.
# Format: docs/nodes.md "Scenario files".
scenario:
  description: run-up 100 -> 800 rpm in 20 s at 5 N m, paper model
  plant:
    model: ../models/paper.yaml
  operating_points:
    - {pinion_speed_rpm: 100.0, input_torque_nm: 5.0, duration_s: 2.0}
    - {pinion_speed_rpm: 100.0, end_speed_rpm: 800.0, input_torque_nm: 5.0, duration_s: 20.0}
    - {pinion_speed_rpm: 800.0, input_torque_nm: 5.0, duration_s: 1.0}
