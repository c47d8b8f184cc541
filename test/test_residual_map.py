"""gear_model.analysis.residual_map: where a residual lies and what leaves such a trace, with known answers."""
import pytest

from gear_model import effects
from gear_model.analysis.residual_map import _load_scaling, describe, hints, load_class


@pytest.mark.parametrize('exponent, words', [(None, 'not measured (one load)'), (-0.8, 'falling with load'),
                                             (0.1, 'independent of load'), (0.5, 'sublinear in load'),
                                             (1.0, 'proportional to load'), (2.0, 'superlinear in load')])
def test_load_class_names_the_exponent(exponent, words):
    assert load_class(exponent) == words


def test_load_scaling_is_the_exponent_between_the_extreme_loads():
    # a ~ T^1 between 5 and 10 N m; a ~ T^0; one load: not measured
    assert _load_scaling([1.0, 2.0], [5.0, 10.0])[0] == pytest.approx(1.0)
    assert _load_scaling([3.0, 3.0], [5.0, 10.0])[0] == pytest.approx(0.0)
    assert _load_scaling([3.0], [10.0])[0] is None
    # only above the noise at the higher load: growing with load
    assert _load_scaling([0.0, 2.0], [5.0, 10.0])[0] > 1.35


def _family(label, shaft, order, exponent, seen_by='DTE and acceleration'):
    return {'family': label, 'shaft': shaft, 'order': order, 'z_score': 50.0, 'share_of_excess': 1.0,
            'parts': {'%d x f_%s' % (order, shaft): 1.0} if shaft else {'mesh harmonic 1': 1.0},
            'sensors': {'dte': 50.0, 'accel': 50.0}, 'seen_by': seen_by, 'accel_better_share': 0.3,
            'load': {'exponent': exponent, 'class': load_class(exponent), 'torques_nm': [5.0, 10.0],
                     'amplitudes_m': [1e-6, 1e-6]}}


def test_a_load_independent_wheel_order_1_points_at_the_wheel_runout():
    location = {'families': [_family('wheel order 1', 'wheel', 1, 0.05)], 'wheel_tooth': None}
    words = hints(location, effects.registered(), {'wheel_runout': 'tried: delta BIC 5, 3 % explained'})
    assert any('eccentricity (runout) of the wheel' in w for w in words), words
    assert any('registered effects with this signature: wheel_runout (tried' in w for w in words), words
    # a tooth defect grows with load: not offered for a load-independent trace
    assert not any('tooth_defect' in w for w in words), words
    assert describe(location) == ['wheel order 1 (z 50.0, 100 % of the excess): 1 x f_wheel 100 %; DTE and '
                                  'acceleration; independent of load (a ~ T^0.05 between 5 and 10 N m)']


def test_an_order_no_effect_declares_asks_for_a_user_effect_and_a_tooth_is_named():
    location = {'families': [_family('pinion order 5', 'pinion', 5, None)],
                'wheel_tooth': {'tooth': 12, 'peak_to_median': 40.0}}
    words = hints(location, effects.registered())
    assert any('pinion order 5: no registered effect declares this signature: write one' in w for w in words)
    assert any('lobing or a cumulative pitch deviation with 5 waves' in w for w in words)
    assert any(w.startswith('wheel tooth 12 holds 40 x the median') for w in words)


def test_an_angle_error_the_accelerometer_does_not_see_is_named_as_such():
    location = {'families': [_family('pinion order 1', 'pinion', 1, 0.0, seen_by='DTE only')], 'wheel_tooth': None}
    location['families'][0]['accel_better_share'] = 0.9
    words = hints(location, effects.registered())
    assert any('an error of the angle measurement' in w for w in words), words
