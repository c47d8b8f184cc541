"""gear_model.bench.actuators: PLC + servo drive (speed mode) on the bench plant, interlocks, powder brake, scenarios."""
import collections
import math
import os

import numpy as np
import pytest

from gear_model.bench.actuators import (PLC_IO_DELAY_SCANS, BrakeParameters, MagneticPowderBrake, ProgramCursor,
                                        RPM_TO_RAD_S, ServoDrive, ServoDriveParameters, load_scenario,
                                        speed_reference_rad_s)
from gear_model.bench.bench_plant import BenchPlant
from gear_model.physics.dynamics import CHANNELS
from gear_model.physics.parameters import ParameterError

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DT = 0.01
N = 500            # samples per scan (10 ms at 50 kHz, one plant block)


def run_bench(drive, brake, n_scans, scenario='paper', events=(), feed_until_s=math.inf, extra_delay_scans=0):
    """PLC + drive (speed mode) + brake on the bench plant, as the nodes and synth_bag run them.

    The plant is :class:`gear_model.bench.bench_plant.BenchPlant` of
    ``config/scenarios/<scenario>.yaml`` (its speed loop is the drive's); the
    commands computed from block ``k`` apply during block
    ``k + PLC_IO_DELAY_SCANS + extra_delay_scans`` (``extra_delay_scans`` > 0:
    commands arriving late). Returns the scan-mean pinion speeds [rpm] and the
    DriveCommand of every scan; the setpoint source is alive until ``feed_until_s``.
    """
    sc = load_scenario(os.path.join(REPO, 'config', 'scenarios', scenario + '.yaml'))
    plant = BenchPlant(sc.plant_model(), 50_000, 5.0, 600.0, True, 0.5, 0.05)
    pending = collections.deque([(None, 0.0)] * (PLC_IO_DELAY_SCANS + extra_delay_scans))
    speeds, commands = [], []
    events = dict(events)
    for k in range(n_scans):
        if k in events:
            events[k]()
        reference_rad_s, load = pending.popleft()
        truth = plant.advance(N, 0.0, load, speed_reference_rad_s=reference_rad_s)
        speeds.append(truth[:, CHANNELS.index('pinion_speed[rad/s]')].mean() / RPM_TO_RAD_S)
        t = (k + 1) * DT
        if t < feed_until_s:
            drive.feed_watchdog(t)
        cmd = drive.scan_plant_block(t, CHANNELS, truth, DT)
        commands.append(cmd)
        pending.append((speed_reference_rad_s(cmd.speed_reference_rpm, cmd.enabled), brake.scan(DT).torque_n_m))
    return np.array(speeds), commands


def test_drive_refuses_900_rpm_and_says_why():
    drive = ServoDrive()
    assert drive.request_setpoint(600.0, 0.0)[0]
    ok, reason = drive.request_setpoint(900.0, 0.1)
    assert not ok and '900' in reason and '800' in reason and 'permissible' in reason
    assert drive.setpoint_rpm == 600.0 and drive.last_rejection == reason and drive.rejections == 1


def test_drive_refuses_setpoint_above_rated_power():
    drive = ServoDrive()
    drive.load_estimate_n_m = 10.0      # present load on the pinion shaft
    ok, reason = drive.request_setpoint(750.0, 0.0)   # 10 N m * 78.5 rad/s / 0.95 = 827 W
    assert not ok and '750 W' in reason
    assert drive.request_setpoint(600.0, 0.0)[0]      # 661 W: fine


def test_drive_load_estimate_is_the_delivered_torque_low_passed():
    drive = ServoDrive(setpoint_rpm=600.0)
    for k in range(200):                               # 2 s = 10 time constants
        drive.scan((k + 1) * DT, 62.8, 10.0, DT)
    assert drive.load_estimate_n_m == pytest.approx(10.0, rel=1e-3)
    assert not drive.request_setpoint(750.0, 2.0)[0]  # the rated-power interlock sees it


def test_drive_output_is_off_at_standstill_and_the_reference_ramps():
    drive = ServoDrive()
    assert not drive.scan(DT, 0.0, 0.0, DT).enabled                          # setpoint 0, at rest
    assert drive.request_setpoint(600.0, DT)[0]
    refs = []
    for k in range(120):
        drive.feed_watchdog((k + 2) * DT)
        refs.append(drive.scan((k + 2) * DT, 0.0, 0.0, DT).speed_reference_rpm)
    np.testing.assert_allclose(refs[:99], 6.0 * np.arange(1, 100))          # 600 rpm/s ramp
    assert refs[-1] == 600.0


def test_drive_torque_limit_falls_with_speed_at_rated_power():
    drive = ServoDrive()
    p = drive.params
    assert drive.torque_limit_n_m(0.0) == pytest.approx(7.16 * 5 * 0.95)
    omega = 600 * RPM_TO_RAD_S
    assert drive.torque_limit_n_m(omega) == pytest.approx(p.rated_power_w * 0.95 / omega)
    limit = drive.torque_limit_n_m(omega)
    assert drive.scan(DT, omega, limit * 1.01, DT).state == 'torque_limit'   # monitored, said so


@pytest.mark.parametrize('scenario', ['paper', 'hidden_input_shaft'],
                         ids=['rigid_pair', 'compliant_input_shaft'])
@pytest.mark.parametrize('extra_delay_scans', [0, 1, 3])
def test_drive_reaches_and_holds_speed_under_a_load_step(scenario, extra_delay_scans):
    """Ramp to 600 rpm, brake program 5 -> 10 N m input torque (BrakeParameters ramp
    and lags): overshoot < 1 %, dip under the step < 3 %, mean from 1.5 s after
    the step within 0.2 % of 600 rpm (as test_nodes.py asserts on the nodes);
    also with commands arriving 1 and 3 scans late (real time under load): a late
    speed reference only delays the ramp, the speed loop is the drive's own.
    Measured (paper / input shaft, no extra delay): overshoot 0.13 / 0.28 %, dip
    2.0 / 0.3 %."""
    drive, brake = ServoDrive(setpoint_rpm=600.0), MagneticPowderBrake()
    brake.request_torque(5.0 * 37 / 21)
    speeds, commands = run_bench(drive, brake, 800, scenario, extra_delay_scans=extra_delay_scans,
                                 events={400: lambda: brake.request_torque(10.0 * 37 / 21)})
    assert speeds[:400].max() < 1.01 * 600.0
    assert abs(speeds[300:400].mean() - 600.0) < 0.002 * 600.0
    assert speeds[400:].min() > 0.97 * 600.0
    assert abs(speeds[550:].mean() - 600.0) < 0.002 * 600.0
    assert commands[-1].torque_n_m == pytest.approx(10.0, rel=0.05)     # the load did step
    assert {c.state for c in commands[150:]} == {'running'}


def test_watchdog_ramps_down_and_switches_the_output_off():
    drive = ServoDrive(ServoDriveParameters(watchdog_timeout_s=0.5), setpoint_rpm=300.0)
    speeds, commands = run_bench(drive, MagneticPowderBrake(), 250, feed_until_s=1.0)
    t = DT * np.arange(1, 251)
    states = [c.state for c in commands]
    assert set(s for s, tk in zip(states, t) if 0.6 < tk < 1.45) == {'running'}
    assert speeds[95] == pytest.approx(300.0, rel=0.01)
    first = t[states.index('watchdog')]
    assert first == pytest.approx(1.5, abs=1.5 * DT)          # last feed at 0.99 s + 0.5 s
    refs = np.array([c.speed_reference_rpm for c in commands])
    assert refs[states.index('watchdog') + 10] < refs[states.index('watchdog')]   # stop ramp
    assert refs[-1] == 0.0 and not commands[-1].enabled and abs(speeds[-1]) < 0.05 * 300.0   # output off
    assert drive.request_setpoint(300.0, 2.6)[0] and not drive.watchdog_tripped


def test_refused_setpoints_do_not_feed_the_watchdog():
    drive = ServoDrive(ServoDriveParameters(watchdog_timeout_s=0.5), setpoint_rpm=300.0)
    refusals = {k: (lambda v=v, t=(k + 1) * DT: drive.request_setpoint(v, t))
                for k, v in ((60, float('nan')), (70, -50.0), (80, 5000.0))}   # 0.61-0.81 s
    _, commands = run_bench(drive, MagneticPowderBrake(), 150, events=refusals, feed_until_s=0.5)
    states = [c.state for c in commands]
    assert drive.rejections == 3 and '5000' in drive.last_rejection
    assert DT * (states.index('watchdog') + 1) == pytest.approx(1.0, abs=1.5 * DT)   # last feed 0.49 s + 0.5 s


def test_brake_step_follows_two_first_order_lags():
    params = BrakeParameters(hysteresis_current_a=0.0, torque_ramp_rate_n_m_per_s=1e6)
    brake = MagneticPowderBrake(params)
    brake.request_torque(20.0)
    t1, t2 = params.current_time_constant_s, params.torque_time_constant_s
    torque = np.array([brake.scan(DT).torque_n_m for _ in range(200)])
    t = DT * np.arange(1, 201)
    expected = 20.0 * (1 - (t1 * np.exp(-t / t1) - t2 * np.exp(-t / t2)) / (t1 - t2))
    # ZOH discretisation of the cascade lags the continuous response by at most ~ one scan
    assert np.max(np.abs(torque - expected)) < 20.0 * DT / t2 * 0.5
    assert torque[-1] == pytest.approx(20.0, rel=1e-3)


def test_brake_soft_start_ramps_the_setpoint():
    params = BrakeParameters(torque_ramp_rate_n_m_per_s=10.0)
    brake = MagneticPowderBrake(params)
    brake.request_torque(20.0)
    commands = [brake.scan(DT).current_command_a * params.torque_per_current_n_m_per_a for _ in range(300)]
    assert commands[0] == pytest.approx(0.1) and commands[99] == pytest.approx(10.0)
    assert commands[199] == pytest.approx(20.0) and commands[-1] == pytest.approx(20.0)


def test_brake_hysteresis_and_remanence():
    params = BrakeParameters(hysteresis_current_a=0.02)
    brake = MagneticPowderBrake(params)
    brake.request_torque(50.0)
    up = [brake.scan(DT).torque_n_m for _ in range(600)][-1]     # 2.5 s ramp + lags
    brake.request_torque(0.0)
    down = [brake.scan(DT).torque_n_m for _ in range(600)][-1]
    half = 0.5 * params.hysteresis_current_a * params.torque_per_current_n_m_per_a
    assert up == pytest.approx(50.0 - half, rel=1e-3)
    assert down == pytest.approx(half, rel=1e-3)                 # remanent torque after release


def test_brake_current_mode_follows_the_torque_current_characteristic():
    params = BrakeParameters()
    brake = MagneticPowderBrake(params)
    assert brake.request_current(0.1)[0] and brake.mode == 'current'
    state = [brake.scan(DT) for _ in range(400)][-1]
    half = 0.5 * params.hysteresis_current_a * params.torque_per_current_n_m_per_a
    assert state.current_a == pytest.approx(0.1, rel=1e-6)
    assert state.torque_n_m == pytest.approx(0.1 * 200.0 / 2.0 - half, rel=1e-4)
    assert state.mode == 'current' and state.setpoint_n_m == pytest.approx(10.0)


def test_brake_torque_fluctuates_about_its_mean_with_the_stated_sd_and_correlation_time():
    """A steady brake stays steady; one with ``torque_fluctuation`` 0.5 % (20 ms) keeps its mean torque and
    scatters about it by 0.5 %, with the lag-one correlation exp(-dt / tau) of a first-order process."""
    steady = MagneticPowderBrake(BrakeParameters(hysteresis_current_a=0.0, torque_ramp_rate_n_m_per_s=1e6))
    params = BrakeParameters(hysteresis_current_a=0.0, torque_ramp_rate_n_m_per_s=1e6, torque_fluctuation=0.005,
                             torque_fluctuation_time_s=0.02, fluctuation_seed=11)
    brake = MagneticPowderBrake(params)
    for b in (steady, brake):
        b.request_torque(20.0)
    for _ in range(300):      # 3 s: the lags settle
        steady.scan(DT), brake.scan(DT)
    calm = np.array([steady.scan(DT).torque_n_m for _ in range(20000)])
    torque = np.array([brake.scan(DT).torque_n_m for _ in range(20000)])
    assert np.ptp(calm) < 1e-6 * 20.0 and steady.fluctuation.factor(DT) == 1.0
    relative = torque / calm - 1.0
    assert np.mean(torque) == pytest.approx(20.0, rel=5e-4)
    assert np.std(relative) == pytest.approx(0.005, rel=0.05)
    lag_one = np.corrcoef(relative[:-1], relative[1:])[0, 1]
    assert lag_one == pytest.approx(math.exp(-DT / 0.02), abs=0.02)
    # the same seed gives the same torque, another seed another
    again = MagneticPowderBrake(params)
    other = MagneticPowderBrake(BrakeParameters(torque_fluctuation=0.005, fluctuation_seed=12))
    assert again.fluctuation.factor(DT) == MagneticPowderBrake(params).fluctuation.factor(DT)
    assert other.fluctuation.factor(DT) != again.fluctuation.factor(DT)
    with pytest.raises(ParameterError, match='torque_fluctuation'):
        BrakeParameters(torque_fluctuation=0.2)


@pytest.mark.parametrize('start', ['rest', 'rolling'])
def test_a_steady_brake_repeats_the_motion_and_a_fluctuating_one_moves_it_with_the_record_seed(tmp_path, start):
    """Two recordings of one bench with other seeds: with a steady brake the plant is deterministic and
    the (noise-free) encoders count the same motion; with the brake's torque fluctuating 0.1 % the seed
    reaches the motion, by a few counts (both starts: the brake model, or the rolling recorder's load)."""
    from gear_bench.bags.reader import load_measurement
    from gear_bench.bags.synthesis import synthesize_bag
    from gear_model.analysis.compare import default_model_path
    from gear_model.physics.model import GearPairModel
    model = GearPairModel.from_yaml(default_model_path())
    angles = {}
    for fluctuation in (0.0, 0.001):
        for seed in (1, 2):
            path = tmp_path / f'{fluctuation}_{seed}'
            synthesize_bag(path, model, [(600, 5.0, 1.5)], seed=seed, start=start,
                           sensor_parameters={'brake': {'torque_fluctuation': fluctuation}})
            angles[fluctuation, seed] = load_measurement(path).pinion_angle_rad
    count = 2 * math.pi / 14400
    assert np.array_equal(angles[0.0, 1], angles[0.0, 2])
    moved = np.max(np.abs(angles[0.001, 1] - angles[0.001, 2])) / count
    assert 1.0 < moved < 200.0, moved


def test_brake_refuses_out_of_range_setpoints():
    brake = MagneticPowderBrake()
    ok, reason = brake.request_torque(250.0)
    assert not ok and '200' in reason
    assert not brake.request_current(-0.1)[0]
    assert not brake.request_torque(float('nan'))[0]


def test_bad_actuator_parameters_name_the_field():
    with pytest.raises(ParameterError, match='reducer_ratio'):
        ServoDriveParameters(reducer_ratio=0.0)
    with pytest.raises(ParameterError, match='torque_time_constant_s'):
        BrakeParameters(torque_time_constant_s=-1.0)
    with pytest.raises(ParameterError, match='setpoint_rpm'):
        ServoDrive(setpoint_rpm=900.0)


def test_program_cursor_reports_each_step_change_and_the_end_once():
    scenario = load_scenario(os.path.join(REPO, 'config', 'scenarios', 'paper.yaml'))
    first = scenario.operating_points[0].duration_s
    cursor = ProgramCursor(scenario)
    assert cursor.advance(0.0) and cursor.point.input_torque_nm == 5.0
    assert not cursor.advance(first - 1e-6)
    assert cursor.advance(first) and cursor.point.input_torque_nm == 10.0
    assert cursor.running
    assert cursor.advance(scenario.total_duration_s) and cursor.point is None
    assert not cursor.running and not cursor.advance(scenario.total_duration_s + 1.0)


def test_scenario_program_and_errors(tmp_path):
    scenario = load_scenario(os.path.join(REPO, 'config', 'scenarios', 'paper.yaml'))
    assert [(op.pinion_speed_rpm, op.input_torque_nm) for op in scenario.operating_points] == \
        [(600.0, 5.0), (600.0, 10.0)]
    first = scenario.operating_points[0].duration_s
    assert scenario.setpoint_at(first - 1e-6).input_torque_nm == 5.0
    assert scenario.setpoint_at(first).input_torque_nm == 10.0
    assert scenario.setpoint_at(scenario.total_duration_s) is None
    assert scenario.gear_ratio == pytest.approx(37 / 21)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('scenario:\n  plant: {model: %s}\n  operating_points:\n'
                   '    - {pinion_speed_rpm: 600.0, input_torque_nm: 5.0, duration_s: -1.0}\n'
                   % os.path.join(REPO, 'config', 'models', 'paper.yaml'))
    with pytest.raises(ParameterError, match=r'operating_points\[0\]\.duration_s'):
        load_scenario(str(bad))


def test_hidden_runout_scenario_hides_an_effect_from_the_paper_model():
    paper = load_scenario(os.path.join(REPO, 'config', 'scenarios', 'paper.yaml')).plant_model()
    hidden = load_scenario(os.path.join(REPO, 'config', 'scenarios', 'hidden_runout.yaml')).plant_model()
    assert set(hidden.effect_names) - set(paper.effect_names) == {'pinion_runout'}
