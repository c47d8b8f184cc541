# ROS 2 parameters of every bench node:
#   python -m gear_bench.nodes.<node> --ros-args --params-file config/bench.yaml -r __ns:=/bench
# Every node declares all its parameters at start; an unknown name, a wrong type or a
# value out of range stops it with a message naming the parameter (docs/nodes.md).
# Units are in the names. "ASSUMED": catalogue-type value the paper does not give.
# Lockstep: add -p use_sim_time:=true to every node (docs/nodes.md). Do NOT add a "/**"
# section here: with one, rcl applies this file's node sections after the -p overrides
# (measured with this rclpy), so "-p speed_up:=0.0" would be silently ignored.

/**/gear_pair:
  ros__parameters:
    mode: plant                  # plant | predictor
    scenario: config/scenarios/paper.yaml   # plant mode: the "physical" pair and its hidden effects
    model: config/models/paper.yaml         # predictor mode: the user's model
    measured_namespace: /bench   # predictor mode: where daq/torque is read
    sample_rate_hz: 50000        # DAQ rate [Hz] (Table 4)
    block_samples: 500           # samples per block (10 ms)
    speed_up: 1.0                # lockstep only: wall-clock pacing factor, 0 = as fast as possible
    duration_s: 0.0              # bench time after which integration stops [s], 0 = until shutdown
    # gates before block 0 (topic=minimum subscriber count): the suite's, as the launch file and
    # `gear-bench up` set them (gear_bench.launcher.start_gates), so no node misses block 0
    start_subscribers: ['truth/plant=5', 'daq/encoders=1', 'daq/accel=1', 'daq/torque=1']
    start_settle_s: 0.5          # wait after the gates are met (DDS matching) [s, wall]
    operating_point_update_s: 0.5    # window of the running load/speed the stiffness follows [s]
    operating_point_tolerance: 0.05  # relative change that rebuilds stiffness + thermal backlash [-]
    status_rate_hz: 2.0          # gear_pair/status rate [Hz, bench time]
    clock_period_s: 0.05         # lockstep: /clock every 5 blocks (20 Hz of bench time) [s]
    drag_torque_nm: 0.05            # plant: bearing and seal drag on the wheel [N m] (BEARING_DRAG_NM)
    speed_loop_bandwidth_hz: 20.0    # plant: the servo drive's speed loop (speed mode, ASSUMED
                                     # auto-tuned bandwidth), integrated with the plant

/**/servo_drive:
  ros__parameters:
    setpoint_rpm: 0.0            # initial speed setpoint at the gear input shaft [rpm]
    scenario: ''                 # PLC program (scenario YAML), '' = topic setpoints only
    max_speed_rpm: 800.0         # interlock: FZ-B-200 permissible speed [rpm] (Table 4)
    rated_power_w: 750.0         # ECMA-C20807S / ASD-B2 rated power [W] (Table 4)
    peak_motor_torque_n_m: 7.16  # ECMA-C20807S peak torque [N m] (ASSUMED, catalogue)
    torque_constant_n_m_per_a: 0.47   # 2.39 N m / 5.1 A rated (ASSUMED, catalogue)
    reducer_ratio: 5.0           # servo reducer (Table 4)
    reducer_efficiency: 0.95     # (ASSUMED, planetary reducer)
    ramp_rate_rpm_per_s: 600.0   # PLC setpoint ramp at the input shaft [rpm/s]
    stop_ramp_rate_rpm_per_s: 1200.0  # watchdog stop ramp [rpm/s]
    watchdog_timeout_s: 1.0      # longest gap between setpoints before ramp-down [s]
    status_rate_hz: 10.0         # drive/status rate [Hz, bench time]

/**/brake:
  ros__parameters:
    control_mode: torque         # torque (setpoint_nm) | current (setpoint_a)
    setpoint_nm: 0.0             # initial brake torque on the wheel shaft [N m]
    setpoint_a: 0.0              # initial excitation current in current mode [A]
    scenario: ''                 # tension-controller program (scenario YAML), '' = topic setpoints
    rated_torque_n_m: 200.0      # FZ-B-200 rated torque [N m] (Table 4)
    rated_current_a: 2.0         # excitation current at rated torque [A] (ASSUMED)
    current_time_constant_s: 0.15   # controller current loop + coil [s] (ASSUMED)
    torque_time_constant_s: 0.10    # powder torque build-up [s] (ASSUMED)
    torque_ramp_rate_n_m_per_s: 20.0   # tension controller soft start/stop, wheel torque [N m/s]
    hysteresis_current_a: 0.002     # magnetisation hysteresis width [A] (ASSUMED)
    torque_fluctuation: 0.0         # sd of the powder torque / its mean [-] (0: steady, as the paper's model)
    torque_fluctuation_time_s: 0.02 # its correlation time [s] (ASSUMED)
    fluctuation_seed: 3             # its generator seed
    status_rate_hz: 10.0         # brake/status rate [Hz, bench time]

/**/encoders:
  ros__parameters:
    pulses_per_rev: 3600         # E6C3-CWZ3EH lines per revolution (Table 4)
    quadrature_factor: 4         # x4 edge counting

/**/torque_meters:
  ros__parameters:
    input_bandwidth_hz: 500.0    # torque channel -3 dB, first order [Hz] (ASSUMED)
    output_bandwidth_hz: 500.0
    input_noise_std_n_m: 0.005   # white noise per sample [N m] (ASSUMED, 20 N m meter)
    output_noise_std_n_m: 0.01   # (ASSUMED, 50 N m meter)
    input_offset_n_m: 0.01       # zero offset [N m] (ASSUMED; prior +-0.2 N m, calibrate)
    output_offset_n_m: -0.02
    input_gain: 1.0              # span: measured / true torque [-] (calibrated meter; prior +-2 %)
    output_gain: 1.0
    speed_bandwidth_hz: 100.0    # speed channel -3 dB [Hz] (ASSUMED)
    speed_resolution_rpm: 0.1    # speed quantization [rpm]
    seed: 1                      # noise generator seed

/**/accelerometer:
  ros__parameters:
    sensitivity_v_per_g: 0.1     # ZHY-6001 100 mV/g (Table 4)
    adc_range_v: 5.0             # DAQ input range +-V
    adc_bits: 16                 # DAQ resolution
    loa_path_gain: 0.1           # m_e / m_seat transmissibility, line of action (ASSUMED; prior x0.1-10)
    x_path_gain: 0.1             # same, x direction (ASSUMED)
    loa_resonance_hz: 2600.0     # mounting-path mode, line of action [Hz] (ASSUMED; prior 1-7 kHz)
    x_resonance_hz: 1900.0       # mounting-path mode, x [Hz] (ASSUMED)
    loa_damping_ratio: 0.05      # (ASSUMED; prior x0.25-4)
    x_damping_ratio: 0.05
    x_angle_from_loa_deg: 70.0   # x horizontal, line of action 20 deg from vertical
    structural_noise_std_m_s2: 0.5   # broadband structure-borne noise at the path input [m/s^2]
    electrical_noise_std_v: 0.0005   # sensor + cable noise [V]
    seed: 2                      # noise generator seed
    response: relative_acceleration  # the seat follows dte'' (Newton: dynamic mesh force / m_e); or mesh_deflection
    sampling: two_sample_mean    # DAQ front end averages over +-1 sample (no folding near 50 kHz); or point
