"""gear_model.analysis.fitting: sweep + bounded least squares with priors, on toy problems with a known answer."""
import math

import numpy as np
import pytest

from gear_model.analysis.fitting import CachedResidual, FreeParameter, choose_forms, fit, refine, sweep


def _toy_signal(values, angle):
    """Order-1 sinusoid (amplitude, phase) plus a Gaussian bump at tooth `tooth` of 37."""
    bump_centre = (values['tooth'] + 0.5) * 2 * np.pi / 37
    bump = values['depth'] * np.exp(-0.5 * ((angle - bump_centre) / 0.03) ** 2)
    return values['amplitude'] * np.sin(angle + values['phase']) + bump


TOY_FREE = (FreeParameter('amplitude', 'm', 0.0, 5.0),
            FreeParameter('phase', 'rad', 0.0, 2 * np.pi, kind='phase'),
            FreeParameter('tooth', '-', 0, 36, kind='integer'),
            FreeParameter('depth', 'm', 0.1, 10.0, log_scale=True))


def test_fit_recovers_amplitude_phase_and_tooth_with_honest_uncertainty():
    rng = np.random.default_rng(3)
    angle = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    truth = {'amplitude': 2.7, 'phase': 4.1, 'tooth': 23, 'depth': 1.4}
    sigma = 0.05
    data = _toy_signal(truth, angle) + rng.normal(0, sigma, angle.size)
    result = fit(lambda v: (data - _toy_signal(v, angle)) / sigma, TOY_FREE)
    assert result.values['tooth'] == 23
    assert result.uncertainty['tooth'] is None
    for name in ('amplitude', 'phase', 'depth'):
        sd = result.uncertainty[name]
        assert 0 < sd < 0.05 * abs(truth[name])
        assert abs(result.values[name] - truth[name]) < 4 * sd, name
    assert result.cost == pytest.approx(angle.size, rel=0.15)   # chi-square ~ n at the truth


def test_fit_respects_bounds():
    angle = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    data = 9.0 * np.sin(angle)             # beyond the amplitude range [0, 5]
    result = fit(lambda v: data - _toy_signal({**v, 'tooth': 0, 'depth': 0.0}, angle), TOY_FREE[:2])
    assert 4.99 <= result.values['amplitude'] <= 5.0
    assert math.isclose(math.cos(result.values['phase']), 1.0, abs_tol=1e-3)


def test_a_prior_holds_what_the_data_cannot_inform_and_says_so():
    """y = a x + b with x all zero: b is informed, a only by its prior (sd ratio ~1)."""
    x = np.zeros(200)
    y = 0.7 + np.random.default_rng(5).normal(0, 0.1, x.size)
    free = (FreeParameter('a', '-', -5.0, 5.0, prior_centre=1.5, prior_sd=0.5),
            FreeParameter('b', '-', -5.0, 5.0, prior_centre=0.0, prior_sd=2.0))
    result = fit(lambda v: (y - v['a'] * x - v['b']) / 0.1, free)
    assert result.values['a'] == pytest.approx(1.5, abs=1e-3)
    assert result.sd_ratio['a'] == pytest.approx(1.0, rel=0.05) and not result.identified('a')
    assert result.values['b'] == pytest.approx(0.7, abs=0.03) and result.identified('b')
    assert result.uncertainty['b'] == pytest.approx(0.1 / math.sqrt(x.size), rel=0.1)


def test_correlated_parameters_are_reported_as_correlated():
    """Only a + b is seen: the fit says so (correlation near -1), the prior keeps both finite."""
    y = np.full(100, 3.0)
    free = tuple(FreeParameter(n, '-', -10.0, 10.0, prior_centre=1.0, prior_sd=1.0) for n in ('a', 'b'))
    result = fit(lambda v: (y - v['a'] - v['b']) / 0.01, free)
    assert result.values['a'] + result.values['b'] == pytest.approx(3.0, abs=1e-3)
    assert result.correlation['a', 'b'] < -0.99


def test_a_form_is_chosen_among_its_choices_and_held_by_the_least_squares():
    """Two forms of a signal (a sine or a square wave of the same amplitude): the sweep picks the form at
    the amplitude it swept to, refine keeps it and fits the amplitude."""
    angle = np.linspace(0, 2 * np.pi, 1000, endpoint=False)
    forms = (np.sin(angle), np.sign(np.sin(angle)))
    data = 1.7 * forms[1] + np.random.default_rng(2).normal(0, 0.05, angle.size)
    free = (FreeParameter('amplitude', 'm', 0.1, 5.0), FreeParameter('shape', '-', 0, 1, kind='form'))
    residual = CachedResidual(lambda v: (data - v['amplitude'] * forms[int(v['shape'])]) / 0.05, free)
    result = refine(residual, sweep(residual))
    assert result.values['shape'] == 1 and result.uncertainty['shape'] is None
    assert result.values['amplitude'] == pytest.approx(1.7, rel=0.01)
    assert choose_forms(residual, dict(result.values, shape=0))['shape'] == 1


def test_a_parameter_on_its_bound_has_no_gauss_newton_sd_and_the_others_keep_theirs():
    angle = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    data = 9.0 * np.sin(angle) + 0.5 + np.random.default_rng(4).normal(0, 0.1, angle.size)
    free = (FreeParameter('amplitude', 'm', 0.0, 5.0), FreeParameter('offset', 'm', -2.0, 2.0))
    result = fit(lambda v: (data - v['amplitude'] * np.sin(angle) - v['offset']) / 0.1, free)
    assert result.values['amplitude'] == pytest.approx(5.0, abs=1e-3)
    assert result.uncertainty['amplitude'] is None
    assert 0.0 < result.uncertainty['offset'] < 0.2


def test_a_diagnosis_reports_no_parameter_finer_than_the_models_tolerance():
    """gear_model.analysis.diagnosis._with_form_floor: a magnitude's sd is at least the tolerance's share
    of it, a phase's at least the tolerance in rad; a larger sd, an index's and a bound's None are kept."""
    from gear_model.analysis.diagnosis import _with_form_floor
    values = {'amplitude': 2.0, 'phase': 1.0, 'tooth': 23, 'depth': 4.0}
    fitted = {'amplitude': 1e-4, 'phase': 1e-5, 'tooth': None, 'depth': 0.5}
    out = _with_form_floor(fitted, values, TOY_FREE, 0.02)
    assert out == {'amplitude': pytest.approx(0.04), 'phase': pytest.approx(0.02), 'tooth': None, 'depth': 0.5}
    assert _with_form_floor(dict(fitted, amplitude=None), values, TOY_FREE, 0.02)['amplitude'] is None
