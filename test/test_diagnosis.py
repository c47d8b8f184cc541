"""Calibrate -> diagnose on benches the model was not made from (issues 8 and 17).

Every bag comes from :mod:`gear_bench.synthetic.drawn_bench`: a bench whose ASSUMED
values (shaft radii x0.7-1.3, inertias x0.7-1.3, backlash x0.5-2, damping,
POM modulus) and sensor chain (accelerometer path gain x0.1-10 and mount
mode 1.5-10 kHz, torque meters +-0.2 N m / +-2 %, drive loop 10-40 Hz, brake
lags) are drawn away from the model's, and whose *forms* are drawn too
(drawn_bench.FORMS: what the accelerometer responds to, point or averaged DAQ
sampling, runouts with or without contact shift, where a crack acts, where the
drive loop closes), recorded by a DAQ-only recorder (no sensor parameters in
the bag), from rest or in steady rolling with the encoders zeroed under load
at a random shaft angle. The analysis starts from the
paper model and the documented chain defaults, calibrates on a healthy run
and diagnoses a faulty run of the same bench; it sees the bags through
gear_bench.bags.reader only, never the draw.

Phases and tooth indices are relative to where the encoders were zeroed:
for a rolling start the test moves the truth into that frame with the
recorded zero angle and the fitted mesh phase (which is checked first).
"""
import math
import os

import numpy as np
import pytest

from gear_bench.bags.reader import load_measurement
from gear_bench.synthetic.drawn_bench import REALISTIC_EFFECTS, draw_bench, in_encoder_frame, record
from gear_model.analysis.calibration import calibrate
from gear_model.bench.chain import MeasurementChain
from gear_model.analysis.compare import compare, default_model_path
from gear_model.analysis.diagnosis import diagnose
from gear_model.physics.model import GearPairModel

BASELINE = GearPairModel.from_yaml(default_model_path())
DEFAULT_CHAIN = MeasurementChain.from_mapping({})
PINION_TEETH, WHEEL_TEETH = BASELINE.params.pinion.teeth, BASELINE.params.wheel.teeth
PITCH_RAD = 2 * math.pi / PINION_TEETH
PHASE_TOLERANCE_RAD = 0.25
RELATIVE_TOLERANCE = 0.25

#: The two benches: one load (the independent simulator's 10 N m) and two loads.
BENCHES = {
    'one_load': {'seed': 31, 'operating_points': [(600.0, 10.0, 6.0)], 'calibration_start': 'rolling'},
    'two_loads': {'seed': 32, 'operating_points': [(600.0, 5.0, 3.5), (600.0, 10.0, 3.5)],
                  'calibration_start': 'rest'},
}

# Parameters the bench's signals cannot pin down at realistic magnitudes: checked, and
# reported as xfail when off (docs/diagnosis.md).
NOT_IDENTIFIABLE = {
    ('input_shaft_compliance', 'motor_inertia_kg_m2'):
        'I_m enters the shaft mode only as 1/I_m + 1/I_p with I_p ~ 4-6e-4 << I_m = 2-5e-3 kg m^2 '
        '(10-20 % of f_s^2)',
    ('input_shaft_compliance', 'shaft_stiffness_n_m_per_rad'):
        'k_s trades against the unidentified I_m (f_s^2 = k_s (1/I_m + 1/I_p)) and the calibrated I_p: '
        'the mode frequency f_s is what the bag pins (checked)',
    ('input_shaft_compliance', 'damping_ratio'):
        'zeta = c_s / (2 sqrt(k_s I_m I_p / (I_m + I_p))) carries the k_s, I_m trade-off: the shaft\'s '
        'damping coefficient c_s is what the bag pins (checked)',
}


#: The bench's drive loop closing on the pinion side of a compliant input shaft (a drawn form) feeds the
#: shaft mode back through the loop: the damping the bag shows is the shaft's and the loop's together,
#: which the replay (its loop on the drive train's rigid-body angle) cannot part (measured on bench 31:
#: -30 %; with the loop on the motor +7 %). Checked, and an xfail when off.
DRIVE_LOOP_DAMPING = ('the bench\'s drive loop closes on the pinion side of the shaft: the mode\'s damping is '
                      'the shaft\'s and the loop\'s together')

_CALIBRATED = {}


@pytest.fixture(scope='module', params=list(BENCHES))
def bench(request, tmp_path_factory):
    """A drawn bench, calibrated on a healthy run: (name, draw, calibration, calibrated model, chain).

    Calibrated once per bench for the module (pytest sets a parametrized module fixture up
    again each time the test order switches benches).
    """
    if request.param not in _CALIBRATED:
        spec = BENCHES[request.param]
        draw = draw_bench(BASELINE, spec['seed'])
        bag = tmp_path_factory.mktemp('cal') / 'healthy'
        record(bag, BASELINE, draw, spec['operating_points'], seed=spec['seed'], start=spec['calibration_start'])
        cal = calibrate(load_measurement(bag), BASELINE, DEFAULT_CHAIN)
        model = cal.calibrated_model()
        _CALIBRATED[request.param] = (request.param, draw, cal, model, MeasurementChain.from_mapping(model.sensors))
    return _CALIBRATED[request.param]


def _record(tmp_path_factory, bench, effects, seed, start):
    name, draw = bench[0], bench[1]
    bag = tmp_path_factory.mktemp('bags') / ('%s_%s' % (name, '_'.join(effects) or 'healthy'))
    angle = record(bag, BASELINE, draw, BENCHES[name]['operating_points'], effects=effects, seed=seed, start=start)
    return load_measurement(bag), angle


# ------------------------------------------------------------------ calibration

def test_calibration_fits_the_drawn_bench(bench):
    name, draw, cal, model, _ = bench
    truth = draw.plant(BASELINE)
    # the stiffness the drawn shaft radius and modulus give together (the bag informs their product)
    for torque in sorted({op[1] for op in BENCHES[name]['operating_points']}):
        k_true = truth.build_spec(torque, 600.0).mean_stiffness_n_m
        k_cal = model.build_spec(torque, 600.0).mean_stiffness_n_m
        k_nominal = BASELINE.build_spec(torque, 600.0).mean_stiffness_n_m
        assert abs(k_cal / k_true - 1) < 0.03, (torque, k_cal, k_true, k_nominal)
    estimate = {e['key']: e for e in cal.estimates}
    damping = draw.overrides['gear_pair.damping_ratio']
    assert abs(estimate['gear_pair.damping_ratio']['value'] / damping - 1) < RELATIVE_TOLERANCE
    gain = draw.sensor_parameters['accelerometer']['loa_path_gain']
    assert abs(estimate['accelerometer.loa_path_gain']['value'] / gain - 1) < RELATIVE_TOLERANCE
    # what a steady run cannot inform is said so, with the run that would
    for key in ('gear_pair.pinion.shaft_radius_m', 'gear_pair.design_backlash_m'):
        assert not estimate[key]['identified'], key
        assert any(key in w and 'identified by' in w for w in cal.summary), key
    # the paper's pair has no transmission error: which form the accelerometer has is not told, and said so
    assert not cal.forms['accelerometer.response']['determined']
    assert any('accelerometer.response' in w and 'not identifiable' in w for w in cal.summary)
    assert cal.healthy, cal.summary
    assert cal.after.ratio < cal.before.ratio
    if name == 'one_load':
        assert any('one load only' in w for w in cal.summary)


def test_uncalibrated_model_on_another_bench_is_told_to_calibrate(bench, tmp_path_factory):
    """Day one: the paper model as installed, on a healthy run of a bench it was not made from."""
    measurement, _ = _record(tmp_path_factory, bench, {}, seed=bench[1].seed + 5, start='rest')
    result = diagnose(measurement, BASELINE, DEFAULT_CHAIN)
    assert result.verdict['kind'] in ('calibration_error', 'no_missing_effect'), result.summary
    assert result.verdict['kind'] != 'missing_effect'


def test_healthy_run_reports_no_missing_effect(bench, tmp_path_factory):
    name, _, _, model, chain = bench
    start = 'rest' if BENCHES[name]['calibration_start'] == 'rolling' else 'rolling'
    measurement, _ = _record(tmp_path_factory, bench, {}, seed=bench[1].seed + 7, start=start)
    result = diagnose(measurement, model, chain)
    assert result.verdict['kind'] == 'no_missing_effect', result.summary


# ------------------------------------------------------------------ hidden effects

@pytest.fixture(scope='module', params=list(REALISTIC_EFFECTS))
def hidden(request, bench, tmp_path_factory):
    """(bench name, effect, truth in the model's frame, diagnosis, measurement, model, chain)."""
    effect = request.param
    name, draw, _, model, chain = bench
    index = list(REALISTIC_EFFECTS).index(effect)
    seed = draw.seed * 100 + index
    truth = REALISTIC_EFFECTS[effect](np.random.default_rng(seed))
    start = ('rest', 'rolling')[(index + (name == 'two_loads')) % 2]
    measurement, angle = _record(tmp_path_factory, bench, {effect: truth}, seed=seed, start=start)
    result = diagnose(measurement, model, chain)
    # the encoders' zero: the mesh phase fitted with the verdict is where the plant's teeth were
    # (mod one pitch; the null's can be off when the hidden effect moves the mesh harmonics)
    offset = (angle - result.mesh_phase_rad) / PITCH_RAD
    assert abs(offset - round(offset)) < 0.02, (angle, result.mesh_phase_rad)
    in_frame = in_encoder_frame(effect, truth, angle - result.mesh_phase_rad, PINION_TEETH, WHEEL_TEETH)
    return name, effect, in_frame, result, measurement, model, chain


def test_hidden_effect_is_the_verdict(hidden):
    name, effect, _, result, *_ = hidden
    assert result.best.name == effect, [(c.name, round(c.delta_bic)) for c in result.candidates]
    assert result.verdict['kind'] == 'missing_effect' and result.verdict['effect'] == effect, result.summary


def _assert_close(name, fitted, truth):
    if 'phase' in name:
        error = abs((fitted - truth + np.pi) % (2 * np.pi) - np.pi)
        assert error <= PHASE_TOLERANCE_RAD, '%s: fitted %.3f rad, truth %.3f rad' % (name, fitted, truth)
    elif isinstance(truth, int):
        assert fitted == truth, '%s: fitted %s, truth %s' % (name, fitted, truth)
    else:
        assert abs(fitted - truth) <= RELATIVE_TOLERANCE * abs(truth), \
            '%s: fitted %.4g, truth %.4g' % (name, fitted, truth)


def test_hidden_effect_parameters_within_25_percent(hidden):
    name, effect, truth, result, _, model, _ = hidden
    fitted = next(c for c in result.candidates if c.name == effect).parameters
    weak = []
    for key, value in truth.items():
        pairs = ([('%s[%d]' % (key, i), v) for i, v in enumerate(value)] if isinstance(value, (tuple, list))
                 else [(key, value)])
        for k, v in pairs:
            try:
                _assert_close(k, fitted[k], v)
            except AssertionError as exc:
                if (effect, key) not in NOT_IDENTIFIABLE:
                    raise
                weak.append('%s (%s)' % (exc, NOT_IDENTIFIABLE[effect, key]))
    if effect == 'input_shaft_compliance':
        from gear_model import effects
        cls = effects.get(effect)
        spec = result.best.model.build_spec(10.0, 600.0)
        f_fit, f_true = cls(**fitted).natural_frequency_hz(spec), cls(**truth).natural_frequency_hz(spec)
        _assert_close('shaft mode frequency [Hz]', f_fit, f_true)
        c_fit, c_true = (model.with_effect(effect, **p).build_spec(10.0, 600.0).shaft_damping_n_m_s_per_rad
                         for p in (fitted, truth))
        try:
            _assert_close('shaft damping coefficient [N m s/rad]', c_fit, c_true)
        except AssertionError as exc:
            if _CALIBRATED[name][1].forms.get('drive_loop') != 'pinion':
                raise
            weak.append('%s (%s)' % (exc, DRIVE_LOOP_DAMPING))
    if weak:
        pytest.xfail('; '.join(weak))


def test_adding_the_fitted_effect_lowers_the_error_on_the_whole_bag(hidden):
    name, effect, _, result, measurement, model, chain = hidden
    candidate = next(c for c in result.candidates if c.name == effect)
    before = compare(measurement, model, chain)
    after = compare(measurement, candidate.model, chain)
    assert after.dte_rms_error_m < before.dte_rms_error_m
    floor = max(c.metrics['floor_dte_residual_rms_m'] for c in before.conditions)
    # the DTE error halves, or it was within a few floors and the effect brings it to the floor
    assert (after.dte_rms_error_m <= 0.5 * before.dte_rms_error_m
            or after.dte_rms_error_m <= 2.0 * floor), (before.dte_rms_error_m, after.dte_rms_error_m, floor)


@pytest.mark.parametrize('response', ['relative_acceleration', 'mesh_deflection'])
def test_calibration_picks_the_accelerometer_form_where_the_bag_can_tell(response, tmp_path):
    """A pair with a static transmission error (E = 3 um at the mesh order): the two accelerometer
    forms differ by ~(2 pi fm)^2 E at fm, and the calibration determines the bench's; the paper's pair
    (E = 0) cannot tell them apart, and the calibration says so (test_calibration_fits_the_drawn_bench)."""
    model = BASELINE.with_overrides({'gear_pair.static_transmission_error_m': 3e-6})
    draw = draw_bench(BASELINE, 41, forms={'accelerometer_response': response,
                                           'accelerometer_sampling': 'two_sample_mean'})
    record(tmp_path / 'healthy', model, draw, [(600.0, 5.0, 2.5), (600.0, 10.0, 2.5)], seed=41, start='rest')
    cal = calibrate(load_measurement(tmp_path / 'healthy'), model, DEFAULT_CHAIN)
    form = cal.forms['accelerometer.response']
    assert form['determined'] and form['value'] == response, form
    assert cal.chain.value('accelerometer.response') == response
    assert cal.calibrated_model().calibration['forms']['accelerometer.response']['determined']


_OVALITY_SCRIPT = r'''
import json, sys
import numpy as np
from gear_bench.bags.reader import load_measurement
from gear_bench.synthetic.drawn_bench import draw_bench, record
from gear_model import effects
from gear_model.analysis.calibration import calibrate
from gear_model.bench.chain import MeasurementChain
from gear_model.analysis.compare import default_model_path
from gear_model.analysis.diagnosis import diagnose
from gear_model.physics.model import GearPairModel
effects.load_file(sys.argv[1])
out, base = sys.argv[2], GearPairModel.from_yaml(default_model_path())
draw = draw_bench(base, 43)
ops = [(600.0, 10.0, 5.0)]
record(out + '/healthy', base, draw, ops, seed=43, start='rolling')
cal = calibrate(load_measurement(out + '/healthy'), base, MeasurementChain.from_mapping({}))
model = cal.calibrated_model()
# a phase at the sweep's grid edge (-pi), where the sweep's phase grid starts
record(out + '/oval', base, draw, ops, effects={'pinion_ovality': {'amplitude_m': 6e-6, 'phase_rad': -3.0}},
       seed=44, start='rest')
result = diagnose(load_measurement(out + '/oval'), model, MeasurementChain.from_mapping(model.sensors))
c = next(c for c in result.candidates if c.name == 'pinion_ovality')
print(json.dumps({'verdict': result.verdict, 'parameters': c.parameters, 'refined': c.refined,
                  'rank': [x.name for x in result.candidates].index('pinion_ovality') + 1}))
'''


def test_a_user_effect_whose_signature_holds_the_excess_is_refined_and_named(tmp_path):
    """A user's two-parameter effect at 2 x the pinion order (6 um, phase -3.0 rad at the sweep grid's
    edge) is refined from several starts because its signature holds the excess, and named with its
    amplitude; the effect file is loaded as --effects-dir loads it (in a process of its own: the registry
    is the process's)."""
    import json
    import subprocess
    import sys
    effect = os.path.join(os.path.dirname(__file__), 'data', 'pinion_ovality.py')
    out = subprocess.run([sys.executable, '-c', _OVALITY_SCRIPT, effect, str(tmp_path)], capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc['refined'], doc
    assert (doc['verdict']['kind'], doc['verdict']['effect']) == ('missing_effect', 'pinion_ovality'), doc
    assert abs(doc['parameters']['amplitude_m'] / 6e-6 - 1) < 0.15, doc['parameters']
    assert abs((doc['parameters']['phase_rad'] + 3.0 + math.pi) % (2 * math.pi) - math.pi) < PHASE_TOLERANCE_RAD
