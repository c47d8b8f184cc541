"""gear_model.actuators: servo drive PLC loop and interlocks, powder brake lags and hysteresis, scenarios."""
import collections
import math
import os

import numpy as np
import pytest

from gear_model.actuators import (PLC_IO_DELAY_SCANS, BrakeParameters, MagneticPowderBrake, ProgramCursor,
                                  RPM_TO_RAD_S, ServoDrive, ServoDriveParameters, load_scenario)
from gear_model.parameters import ParameterError

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DT = 0.01
# Rigid pair reflected to the pinion shaft (config/gear_pair.yaml inertias, z1/z2 = 21/37).
J_PINION = 3.0e-4 + 6.0e-4 * (21 / 37) ** 2


def run_rigid(drive, brake, n_scans, events=(), feed_until_s=math.inf, sub=50, inertia_kg_m2=J_PINION,
              extra_delay_scans=0):
    """Drive + brake on a rigid shaft (Euler sub-steps per scan) with the PLC I/O delay.

    The torques applied during scan ``k`` are the drive's and the brake's
    commands returned by scan ``k - PLC_IO_DELAY_SCANS - extra_delay_scans``
    (zero before), as on the bench (gear_model.actuators.PLC_IO_DELAY_SCANS);
    ``extra_delay_scans`` > 0 models commands that arrive late. The drive reads
    the scan-mean speed (motor angle difference over the scan / scan time).

    Returns the scan-mean speeds [rad/s] and the DriveCommand of every scan.
    The setpoint source is alive (watchdog fed) until ``feed_until_s``.
    """
    delay = PLC_IO_DELAY_SCANS + extra_delay_scans
    omega, speeds, commands = 0.0, [], []
    pending = collections.deque([(0.0, 0.0)] * delay)   # (drive, brake on the pinion) in flight
    events = dict(events)
    for k in range(n_scans):
        if k in events:
            events[k]()
        torque, load = pending.popleft()
        h = DT / sub
        total = 0.0
        for _ in range(sub):
            omega += h / inertia_kg_m2 * (torque - load * math.tanh(omega / 0.5))
            total += omega
        mean = total / sub
        speeds.append(mean)
        t = (k + 1) * DT
        if t < feed_until_s:
            drive.feed_watchdog(t)
        commands.append(drive.scan(t, mean, DT))
        pending.append((commands[-1].torque_n_m, brake.scan(DT).torque_n_m * 21 / 37))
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


def test_load_observer_is_what_holds_the_speed():
    """Same 5 -> 10 N m brake program on the rigid pair, nominal PLC delay: the
    observer (defaults) keeps the dip under 17 %, the plain PI (observer off)
    lets the speed collapse by more than half."""
    plain = ServoDrive(ServoDriveParameters(inertia_estimate_kg_m2=0.0), setpoint_rpm=600.0)
    observed = ServoDrive(setpoint_rpm=600.0)
    dips = []
    for drive in (plain, observed):
        brake = MagneticPowderBrake()
        speeds, _ = run_rigid(drive, brake, 500, events={150: lambda: brake.request_torque(5.0 * 37 / 21),
                                                         300: lambda: brake.request_torque(10.0 * 37 / 21)})
        dips.append(1 - speeds[300:].min() / (600 * RPM_TO_RAD_S))
    assert dips[1] < 0.17 < 0.5 < dips[0]


def _oscillation(speeds, start, stop):
    """Peak-to-peak of the scan-mean speed in scans [start, stop) [rad/s]."""
    window = speeds[start:stop]
    return float(window.max() - window.min())


@pytest.mark.parametrize('inertia, settled_scan', [(J_PINION, 200), (3.5e-3, 350)],
                         ids=['rigid_pair', 'servo_side_inertia'])
def test_drive_is_stable_and_damped_with_the_plc_delay(inertia, settled_scan):
    """Nominal PLC_IO_DELAY_SCANS, both inertias of ServoDriveParameters' docstring:
    the 0 -> 600 rpm ramp (1 s at 600 rpm/s) overshoots < 10 % (measured 4.4 % and
    8.0 %), the deviation then decays (each later half second quieter) to within
    0.2 % after 2 s (rigid pair) / 3.5 s (servo-side inertia)."""
    drive = ServoDrive(setpoint_rpm=600.0)
    speeds, commands = run_rigid(drive, MagneticPowderBrake(), 400, inertia_kg_m2=inertia)
    target = 600 * RPM_TO_RAD_S
    dev = np.abs(speeds / target - 1)
    assert speeds.max() < 1.10 * target
    assert np.all(dev[settled_scan:] < 0.002)
    assert dev[100:150].max() > dev[150:200].max() > dev[200:250].max()
    assert {c.state for c in commands[150:]} == {'running'}


def _late_command_run(inertia, extra):
    speeds, _ = run_rigid(ServoDrive(setpoint_rpm=600.0), MagneticPowderBrake(), 400,
                          inertia_kg_m2=inertia, extra_delay_scans=extra)
    return np.abs(speeds / (600 * RPM_TO_RAD_S) - 1)


_LATE = [pytest.param(J_PINION, 1, 0.5, 0.02, id='rigid_pair+1', marks=pytest.mark.xfail(
             strict=True, reason='KNOWN LIMITATION (docs/assumptions.md): unstable with 1 scan late')),
         pytest.param(J_PINION, 2, 0.9, 0.1, id='rigid_pair+2', marks=pytest.mark.xfail(
             strict=True, reason='KNOWN LIMITATION (docs/assumptions.md): unstable with 2 scans late')),
         pytest.param(3.5e-3, 1, 0.5, 0.02, id='servo_side_inertia+1'),
         pytest.param(3.5e-3, 2, 0.9, 0.1, id='servo_side_inertia+2')]


@pytest.mark.parametrize('inertia, extra, decay, final', _LATE)
def test_drive_stays_stable_when_commands_are_late(inertia, extra, decay, final):
    """Total delay PLC_IO_DELAY_SCANS + 1 / + 2 (commands arriving late): the
    oscillation after the ramp stays bounded (< 15 %) and decays (last second
    under ``decay`` times the second before, under ``final`` at 4 s). Servo-side
    inertia: measured 6.7 % -> 0.4 % (+1) and 3.9 % -> 1.7 % (+2, slowly). The
    rigid pair is unstable with the defaults: the strict xfails pin that."""
    dev = _late_command_run(inertia, extra)
    assert dev[100:].max() < 0.15                   # after the 1 s ramp
    assert dev[300:].max() < decay * dev[200:300].max()
    assert dev[-50:].max() < final


def test_drive_torque_limit_falls_with_speed_at_rated_power():
    drive = ServoDrive()
    p = drive.params
    assert drive.torque_limit_n_m(0.0) == pytest.approx(7.16 * 5 * 0.95)
    omega = 600 * RPM_TO_RAD_S
    assert drive.torque_limit_n_m(omega) == pytest.approx(p.rated_power_w * 0.95 / omega)


@pytest.mark.parametrize('inertia, max_dip, settled', [(J_PINION, 0.17, 250), (3.5e-3, 0.22, 350)],
                         ids=['rigid_pair', 'servo_side_inertia'])
def test_drive_reaches_and_holds_speed_under_a_load_step(inertia, max_dip, settled):
    """Brake program 5 -> 10 N m input torque (BrakeParameters ramp and lags) at
    600 rpm, nominal PLC delay: the mean after 1.5 s is within 0.2 % (as
    test_nodes.py::test_drive_holds_speed_under_the_load_step), the dip stays under
    ``max_dip`` (measured 14.7 % rigid pair, 19.5 % servo-side inertia) -- NOT the
    3 % that ROS test asks (docs/assumptions.md) -- and the speed is back within
    0.2 % after 2.5 s / 3.5 s. Measured mean after 1.5 s: 0.05 % / 0.02 %."""
    drive, brake = ServoDrive(setpoint_rpm=600.0), MagneticPowderBrake()
    speeds, _ = run_rigid(drive, brake, 700, inertia_kg_m2=inertia, events={
        150: lambda: brake.request_torque(5.0 * 37 / 21),
        300: lambda: brake.request_torque(10.0 * 37 / 21)})
    target = 600 * RPM_TO_RAD_S
    assert abs(speeds[140] - target) < 0.05 * target          # ramp (1 s) done
    assert abs(speeds[290] - target) < 0.04 * target          # after the 0 -> 5 N m step
    after = speeds[300:]
    assert after.min() > (1 - max_dip) * target
    assert abs(after[150:].mean() - target) < 0.002 * target
    assert np.all(np.abs(after[settled:] - target) < 0.002 * target)


def test_watchdog_ramps_down_when_setpoints_stop():
    drive = ServoDrive(ServoDriveParameters(watchdog_timeout_s=0.5), setpoint_rpm=300.0)
    speeds, commands = run_rigid(drive, MagneticPowderBrake(), 250, feed_until_s=1.0)
    t = DT * np.arange(1, 251)
    states = [c.state for c in commands]
    assert set(s for s, tk in zip(states, t) if 0.6 < tk < 1.45) == {'running'}
    assert speeds[95] == pytest.approx(300 * RPM_TO_RAD_S, rel=0.025)   # 0.45 s after the ramp, PLC delay
    first = t[states.index('watchdog')]
    assert first == pytest.approx(1.5, abs=1.5 * DT)          # last feed at 0.99 s + 0.5 s
    assert commands[-1].ramped_setpoint_rpm == 0.0 and abs(speeds[-1]) < 0.05 * 300 * RPM_TO_RAD_S
    assert drive.request_setpoint(300.0, 2.6)[0] and not drive.watchdog_tripped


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
