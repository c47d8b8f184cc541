"""gear_model.analysis.compare on bags synthesized by the offline bench (gear_bench.bags.synthesis)."""
import json
import re
import subprocess
import sys

import numpy as np
import pytest

from gear_bench.bags.reader import load_measurement
from gear_bench.bags.synthesis import synthesize_bag
from gear_model.bench.chain import MeasurementChain
from gear_model.analysis.compare import compare as compare_with_chain, compare_history, default_model_path
from gear_model.analysis.measurement import find_segments, oscillation
from gear_model.physics.model import GearPairModel
from gear_model.physics.parameters import ParameterError


def compare(measurement, model, **kwargs):
    """compare through the chain the bench recorded in the bag (this project's recorder writes it)."""
    return compare_with_chain(measurement, model, MeasurementChain.from_mapping(measurement.sensor_parameters),
                              **kwargs)

RUNOUT = {'eccentricity_m': 2e-5, 'phase_rad': 0.3}


@pytest.fixture(scope='module')
def model():
    return GearPairModel.from_yaml(default_model_path())


@pytest.fixture(scope='module')
def null_bag(model, tmp_path_factory):
    path = tmp_path_factory.mktemp('null') / 'bag'
    synthesize_bag(path, model, [(600, 5.0, 2.6), (600, 10.0, 2.0)], storage='mcap', seed=3)
    return load_measurement(path)


@pytest.fixture(scope='module')
def runout_bag(model, tmp_path_factory):
    d = tmp_path_factory.mktemp('runout')
    synthesize_bag(d / 'bag', model.with_effect('pinion_runout', **RUNOUT), [(600, 5.0, 3.0)],
                   storage='sqlite3', seed=4, truth_path=d / 'truth.json')
    return load_measurement(d / 'bag'), json.loads((d / 'truth.json').read_text()), d / 'bag'


def test_segments_follow_the_program(null_bag):
    segs = null_bag.segments
    assert len(segs) == 2
    for seg, torque in zip(segs, (5.0, 10.0)):
        assert seg.pinion_speed_rpm == pytest.approx(600, abs=2)
        assert seg.input_torque_nm == pytest.approx(torque, rel=0.05)
        assert seg.output_torque_nm == pytest.approx(torque * 37 / 21, rel=0.05)
    # the brake lags its setpoint step at 2.6 s by 0.1-0.15 s: no condition holds the transition
    assert segs[0].stop_s <= 2.7 + 1e-9 and segs[1].start_s >= 2.6 + 0.3


def test_null_case_is_at_the_floor(null_bag, model):
    result = compare(null_bag, model)
    for c in result.conditions:
        m = c.metrics
        assert m['dte_rms_error_m'] <= 2 * m['floor_dte_residual_rms_m']
        assert m['dte_rms_error_m'] < 0.1 * m['dte_rms_measured_m']
        # measured -2.00 % at 5 N m, -1.65 % at 10 N m (seeds 3-5; -1.74 % at 5 N m before the plant had
        # its 0.05 N m bearing drag): a bias of the peak statistic, the RMS error is the floor's
        assert abs(m['max_dte_error_pct']) < 2.5
        assert abs(m['dte_mean_error_m']) < 1e-6
        assert m['accel_rms_error_m_s2'] < 0.1 * m['accel_rms_measured_m_s2']
        assert m['replay_pinion_angle_error_rms_rad'] < 0.003 and m['replay_angle_locked']
        assert abs(m['mesh_phase_rad']) < 0.005          # encoders zeroed at rest at the model's zero
        assert 'the residual is at the measurement floor' in c.summary
    assert any(w.startswith('from 4.9') and '(x2.0' in w for w in result.summary)    # split by operating point
    # the load doubles the DTE fluctuation (Table 5 trend), measured and modelled alike
    lo, hi = result.conditions
    assert hi.metrics['dte_rms_measured_m'] > 1.5 * lo.metrics['dte_rms_measured_m']


def test_hidden_runout_is_named_by_its_order(runout_bag, model):
    measurement, truth, _ = runout_bag
    assert 'pinion_runout' in truth['model']['effects']     # the truth lives beside the bag only
    (c,) = compare(measurement, model).conditions
    said = re.search(r"the residual's energy is (\d+) % at pinion order 1( and its sidebands around fm)?,", c.summary)
    assert said and int(said.group(1)) >= 80
    family, fraction = c.split['families'][0]['family'], c.split['families'][0]['fraction']
    assert family == 'pinion order 1' and fraction > 0.8
    first_order = next(o for o in c.orders if o['label'] == '1fp')
    assert first_order['residual_m'] == pytest.approx(RUNOUT['eccentricity_m'], rel=0.25)
    assert first_order['residual_energy_fraction'] > 0.8
    assert c.metrics['dte_rms_error_m'] > 10 * c.metrics['floor_dte_residual_rms_m']


def test_history_error_falls_when_the_effect_is_added(runout_bag, model):
    measurement, _, _ = runout_bag
    history = compare_history(measurement, model, MeasurementChain.from_mapping(measurement.sensor_parameters),
                              [('pinion_runout', RUNOUT)])
    assert [label for label, _ in history] == ['model', '+pinion_runout']
    before, after = (r.dte_rms_error_m for _, r in history)
    assert after < 0.1 * before
    doc = json.loads(json.dumps(history[1][1].to_json()))
    assert doc['effects'][-1] == 'pinion_runout'
    row = doc['conditions'][0]
    for key in ('dte_rms_error_m', 'max_dte_error_pct', 'accel_rms_error_m_s2', 'floor_dte_residual_rms_m',
                'orders', 'accel_orders', 'split', 'summary'):
        assert key in row
    fm_accel = next(o for o in row['accel_orders'] if o['label'] == 'fm')
    assert fm_accel['measured_m_s2'] > 10 * fm_accel['residual_m_s2']     # the model predicts the mesh order
    assert set(row['split']['by_order']) == {'mesh', 'pinion_order', 'pinion_sideband', 'wheel_order',
                                             'wheel_sideband'}
    assert len(row['split']['by_wheel_tooth_m']) == 37


def test_tooth_defect_is_located_on_its_wheel_tooth(model, tmp_path):
    plant = model.with_effect('tooth_defect', wheel_tooth=7, stiffness_loss=0.3)
    synthesize_bag(tmp_path / 'bag', plant, [(600, 10.0, 2.8)], seed=5)
    (c,) = compare(load_measurement(tmp_path / 'bag'), model).conditions
    assert int(np.argmax(c.split['by_wheel_tooth_m'])) == 7
    assert 'wheel tooth 7 stands out' in c.summary
    # 'many' or, with wheel order 1 listed on its own (the drive's speed loop answers the
    # once-per-revolution stiffness loss), 'other' wheel orders
    assert 'wheel orders and their sidebands (a local feature of one wheel revolution)' in c.summary


def test_find_segments_splits_at_steps_ramps_and_gaps():
    fs = 1000.0
    t = np.arange(int(6 * fs)) / fs
    speed = np.clip(t / 1.0, 0, 1) * 600.0
    torque = np.where(t < 3.5, 5.0, 10.0)
    wheel_rpm = speed * 21 / 37
    segs = find_segments(t, speed, torque, torque * 37 / 21, wheel_rpm, settle_s=0.2)
    assert [round(s.input_torque_nm) for s in segs] == [5, 10]
    assert segs[0].start_s == pytest.approx(1.2, abs=0.06) and segs[0].stop_s == pytest.approx(3.5, abs=0.06)
    gapped = find_segments(t, speed, torque, torque * 37 / 21, wheel_rpm, settle_s=0.2, gap_times_s=[2.5])
    assert len(gapped) == 3 and gapped[1].start_s >= 2.5


def test_a_speed_meter_alternating_between_two_counts_is_a_steady_condition():
    """At 200 rpm a speed meter's window means alternate 200.8 / 199.2 rpm: a plateau, not the onset of
    a step. (Measured on a drawn bench at 200 rpm: no condition was found before the trailing trim
    allowed for the plateau's own scatter.)"""
    fs = 1000.0
    t = np.arange(int(6 * fs)) / fs
    speed = 200.0 + 0.8 * (-1.0) ** np.floor(t / 0.05)
    torque = np.full(t.size, 10.0)
    segs = find_segments(t, speed, torque, torque * 37 / 21, speed * 21 / 37)
    assert len(segs) == 1 and segs[0].stop_s - segs[0].start_s > 5.5, segs


@pytest.mark.parametrize('share', [0.01, 0.03])
def test_a_speed_scattering_about_a_steady_mean_is_one_condition_and_steps_stay_where_they_are(share):
    """A fluctuating brake behind a slow speed loop scatters the 50 ms window means by +-1 % of
    450 rpm (measured on a drawn bench with a 1 % brake fluctuation: the record broke into pieces and
    the longest, 0.8 s, was the only condition; at 3 % none was left). Judged through the running
    median, with the record's own scatter allowed for, it is one plateau; the load step and the end
    of the ramp are found where they are."""
    fs = 1000.0
    t = np.arange(int(8 * fs)) / fs
    rng = np.random.default_rng(3)
    scatter = np.repeat(rng.standard_normal(t.size // 25 + 1), 25)[:t.size]    # 25 ms correlation
    speed = np.clip(t / 0.5, 0, 1) * 450.0 * (1.0 + share * scatter)
    torque = np.where(t < 4.5, 5.0, 10.0) * (1.0 + share * scatter)
    segs = find_segments(t, speed, torque, torque * 37 / 21, speed * 21 / 37, settle_s=0.2)
    assert [round(s.input_torque_nm) for s in segs] == [5, 10], segs
    assert segs[0].start_s == pytest.approx(0.7, abs=0.1) and segs[0].stop_s == pytest.approx(4.5, abs=0.06)
    assert segs[1].start_s == pytest.approx(4.7, abs=0.06) and segs[1].stop_s > 7.9


def test_a_record_whose_drive_train_oscillates_says_so_instead_of_record_longer():
    """A shaft resonance swinging the speed +-20 % has no steady condition; the reason given is the
    oscillation with its size, not the length of the record. A steady record gives no such reason."""
    fs = 50_000.0
    t = np.arange(int(2 * fs)) / fs
    rng = np.random.default_rng(0)
    steady = oscillation(t, 600.0 + 0.5 * rng.standard_normal(t.size), 5.0 + 0.05 * rng.standard_normal(t.size))
    assert steady == ''
    swing = np.sin(2 * np.pi * 525.0 * t)
    words = oscillation(t, 750.0 + 150.0 * swing, 8.0 + 50.0 * swing)
    assert 'oscillates' in words and '+-106 rpm' in words and 'about 750 rpm' in words and '+-35.4 N m' in words
    # 525 Hz at 12.5 Hz of pinion: 42 pinion orders, twice the mesh order of 21 teeth
    assert 'at 525 Hz (42.00 pinion orders)' in words and 'input_shaft_compliance' in words
    # 520 Hz: whole cycles in every 0.05 s window, so the window means are steady: still no condition
    swing = np.sin(2 * np.pi * 520.0 * t)
    speed, torque = 750.0 + 150.0 * swing, 8.0 + 50.0 * swing
    assert find_segments(t, speed, torque, torque * 37 / 21, speed * 21 / 37) == []


def test_compare_without_a_condition_says_so(null_bag, model):
    with pytest.raises(ParameterError, match='segments'):
        compare(null_bag, model, segments=[])


def test_compare_command_json_report_and_history(runout_bag, tmp_path):
    bag_dir = runout_bag[2]
    out = subprocess.run([sys.executable, '-m', 'gear_bench.cli', 'compare', str(bag_dir), '--json',
                          '--add', 'pinion_runout=eccentricity_m=2e-5,phase_rad=0.3', '--report',
                          str(tmp_path / 'report')], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert [h['step'] for h in doc['history']] == ['model', '+pinion_runout']
    assert doc['history'][1]['dte_rms_error_m'] < 0.1 * doc['history'][0]['dte_rms_error_m']
    for key in ('bag', 'model', 'effects', 'conditions', 'by_operating_point', 'summary', 'warnings'):
        assert key in doc
    names = {p.name for p in (tmp_path / 'report').iterdir()}
    assert {'report.md', 'history.png', 'c0_dte_overlay.png', 'c0_spectra.png', 'c0_residual_spectrum.png',
            'c0_residual_angle.png'} <= names
    assert '+pinion_runout' in (tmp_path / 'report' / 'report.md').read_text()


def test_an_acceleration_error_is_reported_only_where_the_accelerometer_did_not_clip(model, tmp_path):
    # the DAQ's range at +-3 g: the accelerometer clips at 12 N m (9 % of its samples on the rails,
    # measured), not at 2 N m. A clipped acceleration is left out of the comparison, so an error of
    # it would be the clipping's (bench 75 of the 800 rpm study: "it raises compare's acceleration
    # error 94.6 -> 105 m/s^2" of a runout fitted to a clipped 20 N m bag)
    bag = tmp_path / 'clipped'
    synthesize_bag(bag, model, [(600.0, 2.0, 2.5), (600.0, 12.0, 2.5)], seed=4, start='rolling',
                   sensor_parameters={'accelerometer': {'adc_range_v': 0.3}})
    measurement = load_measurement(bag)
    assert [measurement.accel_saturation(s)[0] > 1e-2 for s in measurement.segments] == [False, True]
    out = subprocess.run([sys.executable, '-m', 'gear_bench.cli', 'compare', str(bag), '--json', '--report',
                          str(tmp_path / 'report')], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    low, high = doc['conditions']
    assert high['accel_rms_error_m_s2'] is None and low['accel_rms_error_m_s2'] > 0.0
    assert doc['accel_rms_error_m_s2'] == pytest.approx(low['accel_rms_error_m_s2'], rel=1e-12)
    assert doc['history'][0]['accel_rms_error_m_s2'] == pytest.approx(low['accel_rms_error_m_s2'], rel=1e-12)
    report = (tmp_path / 'report' / 'report.md').read_text()
    assert re.search(r'\| 600 rpm, 12\.\d\d N m \|.*\| n/a \|$', report, re.M), report
    table = subprocess.run([sys.executable, '-m', 'gear_bench.cli', 'compare', str(bag)], capture_output=True,
                           text=True, timeout=120)
    assert re.search(r'^600 rpm 12\.\d\d N m .* n/a$', table.stdout, re.M), table.stdout
    # the diagnosis's error figures (error_before / error_after, what "raises compare's error" weighs)
    # are compare's: the acceleration's over the unclipped condition alone, none with every one clipped
    from gear_model.analysis.diagnosis import _errors
    from gear_model.analysis.residual import Comparison
    from gear_model.analysis.calibration import CALIBRATION_TOLERANCE
    chain = MeasurementChain.from_mapping(measurement.sensor_parameters)
    comparison = Comparison(measurement, model, chain, CALIBRATION_TOLERANCE, accel_gain_sd=0.0)
    evaluation = comparison.evaluate(model)[0]
    targets = comparison.targets['full']
    assert _errors(evaluation, targets)['accel_rms_m_s2'] == pytest.approx(evaluation.rms_error('accel', 0), rel=1e-12)
    assert 'accel_rms_m_s2' not in _errors(evaluation, targets[1:]) and 'dte_rms_m' in _errors(evaluation, targets[1:])


def test_compare_command_bad_input_is_one_line(tmp_path):
    out = subprocess.run([sys.executable, '-m', 'gear_bench.cli', 'compare', str(tmp_path), '--add', 'nope'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.startswith('gear-bench compare: error: effects.nope')
    assert 'Traceback' not in out.stderr


@pytest.mark.parametrize('argv, message', [
    (['compare', '{bag}', '--report', '/nonexistent/report'],
     'gear-bench compare: error: --report /nonexistent/report: the directory /nonexistent does not exist'),
    (['diagnose', '{bag}', '--write', '/nonexistent/m.yaml'],
     'gear-bench diagnose: error: --write /nonexistent/m.yaml: the directory /nonexistent does not exist'),
    (['calibrate', '{bag}', '--write', '{tmp}'], 'gear-bench calibrate: error: --write {tmp} is a directory'),
    (['compare', '{bag}', '--window', '3'], "gear-bench compare: error: --window '3': give START:END"),
    (['diagnose', '{bag}', '--window', '50:60'], 'gear-bench diagnose: error: window 50:60 s is empty'),
])
def test_analysis_commands_check_their_outputs_and_window_before_any_work(runout_bag, tmp_path, argv, message):
    fill = {'bag': str(runout_bag[2]), 'tmp': str(tmp_path)}
    out = subprocess.run([sys.executable, '-m', 'gear_bench.cli'] + [a.format(**fill) for a in argv],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert out.stderr.startswith(message.format(**fill)), out.stderr
    assert 'Traceback' not in out.stderr


def test_dropped_blocks_are_reported_and_no_condition_spans_them(model, tmp_path):
    from gear_bench.bags.reader import read_bag
    from gear_bench.bags.synthesis import write_block_bag
    synthesize_bag(tmp_path / 'full', model, [(600, 5.0, 4.0)], seed=6)
    bag = read_bag(tmp_path / 'full')
    lost = set(range(250, 253))      # 30 ms lost at t = 2.5 s on every DAQ topic
    streams = {}
    for topic, ts in bag.topics.items():
        per = ts.data.shape[0] // ts.n_blocks
        streams[topic] = [(int(ts.time_ns[k * per]), ts.fs_hz, k, ts.channels, ts.data[k * per:(k + 1) * per])
                          for k in range(ts.n_blocks) if not (ts.fs_hz == 50_000 and k in lost)]
    write_block_bag(tmp_path / 'dropped', streams)
    measurement = load_measurement(tmp_path / 'dropped')
    assert any('3 block(s) dropped after seq=249' in w for w in measurement.warnings)
    assert len(measurement.segments) == 2     # before the gap [.., 2.5 s) and after it [2.53 s, ..)
    assert all(s.stop_s <= 2.5 + 1e-6 or s.start_s >= 2.53 for s in measurement.segments)
    result = compare(measurement, model)
    assert any('dropped' in w for w in result.to_json()['warnings'])
    assert all(c.metrics['dte_rms_error_m'] <= 3 * c.metrics['floor_dte_residual_rms_m'] for c in result.conditions)


def test_torque_meter_on_its_own_rate_is_interpolated_with_a_warning(model, tmp_path):
    from gear_bench.bags.reader import read_bag
    from gear_bench.bags.synthesis import write_block_bag
    synthesize_bag(tmp_path / 'full', model, [(600, 5.0, 3.0)], seed=7)
    bag = read_bag(tmp_path / 'full')
    streams = {}
    for topic, ts in bag.topics.items():
        per = ts.data.shape[0] // ts.n_blocks
        rows = slice(None, None, 50) if topic.endswith('daq/torque') else slice(None)   # 1 kHz meter
        fs = 1000 if topic.endswith('daq/torque') else ts.fs_hz
        streams[topic] = [(int(ts.time_ns[k * per]), fs, k, ts.channels, ts.data[k * per:(k + 1) * per][rows])
                          for k in range(ts.n_blocks)]
    write_block_bag(tmp_path / 'slow_meter', streams)
    measurement = load_measurement(tmp_path / 'slow_meter')
    assert any('/bench/daq/torque is not sampled with the encoders' in w for w in measurement.warnings)
    (seg,) = measurement.segments
    assert seg.input_torque_nm == pytest.approx(5.0, rel=0.05)
    (c,) = compare(measurement, model).conditions
    assert c.metrics['dte_rms_error_m'] <= 2 * c.metrics['floor_dte_residual_rms_m']


def test_a_bag_started_under_load_compares_the_fluctuation_only(model, tmp_path):
    """Encoders zeroed in steady rolling at an arbitrary angle: no max-DTE figure, mesh phase found."""
    angle = 1.234
    synthesize_bag(tmp_path / 'bag', model, [(600, 10.0, 3.0)], seed=8, start='rolling',
                   initial_pinion_angle_rad=angle)
    measurement = load_measurement(tmp_path / 'bag')
    assert measurement.encoder_zero == 'under_load'
    (c,) = compare(measurement, model).conditions
    m = c.metrics
    assert m['max_dte_error_pct'] is None and m['max_dte_measured_m'] is None and m['dte_mean_known'] is False
    assert 'zeroed under load' in c.summary and 'max DTE' not in c.summary
    pitch = 2 * np.pi / 21
    offset = (angle - m['mesh_phase_rad']) / pitch
    assert abs(offset - round(offset)) < 0.01          # the model's teeth put where the plant's were
    assert m['dte_rms_error_m'] < 0.05 * m['dte_rms_measured_m']


def _cli(*args):
    return subprocess.run([sys.executable, '-m', 'gear_bench.cli', *args], capture_output=True, text=True,
                          timeout=120)


def _help(capsys, *args):
    """``gear-bench ARGS --help`` in this process (argparse exits 0 after printing it)."""
    from gear_bench.cli import main
    with pytest.raises(SystemExit) as done:
        main([*args, '--help'])
    assert done.value.code == 0
    return capsys.readouterr().out


def test_benchmarks_are_sub_commands_of_one_command_and_the_old_names_say_they_are_deprecated(capsys):
    assert _cli('benchmark', '--help').returncode == 0        # once through the real entry point
    listed = _help(capsys, 'benchmark')
    for name in ('plant', 'bench', 'calibrate', 'diagnose', 'campaign', 'orders'):
        assert name in listed, listed
    for sub in ('plant', 'bench', 'calibrate', 'diagnose', 'campaign', 'orders'):
        assert '--json' in _help(capsys, 'benchmark', sub), sub
    top = _help(capsys)
    for old, new in (('bench-benchmark', 'bench'), ('calibrate-benchmark', 'calibrate'),
                     ('diagnose-benchmark', 'diagnose'), ('campaign-benchmark', 'campaign')):
        assert old in top and 'deprecated: gear-bench benchmark %s' % new in ' '.join(top.split()), old
