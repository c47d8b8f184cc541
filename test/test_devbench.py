"""Calibrate -> diagnose on bench D, bags of an independent simulator (issue 17, shared/devbench).

The simulator was written apart from this project: the paper's physics, but its
own forms wherever the paper is silent (how an effect enters the mesh, what the
accelerometer responds to, how the drive and brake behave, how the sensors
quantize). Its bags hold what a DAQ records and nothing else. The workflow is the
README's, through the CLI as a user runs it: ``calibrate`` on the healthy two-load
bag, then ``diagnose`` every bag with the calibrated model; the combination bag
is diagnosed round by round (``--write``, then ``--model``) until nothing is left.

The answer key is read only to judge the verdicts; nothing in the project keys on
bench D (the acceptance runs on other benches of the same simulator). Bags are
made once per machine into a cache outside the repository
(``$GEAR_BENCH_DEVBENCH_CACHE``, default ``~/.cache/gear_bench/devbench``). The
development set is found at ``$GEAR_BENCH_DEVBENCH`` or ``../shared/devbench``
next to the repository; without it the module is skipped, saying so.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DEVBENCH = Path(os.environ.get('GEAR_BENCH_DEVBENCH', REPO.parent / 'shared' / 'devbench'))
CACHE = Path(os.environ.get('GEAR_BENCH_DEVBENCH_CACHE', Path.home() / '.cache' / 'gear_bench' / 'devbench'))
#: A fitted amplitude lies within this share of the key, or the verdict states the form's remainder.
AMPLITUDE_TOLERANCE = 0.15

pytestmark = pytest.mark.skipif(not (DEVBENCH / 'answer_key.json').is_file(),
                                reason='no development set at %s (set GEAR_BENCH_DEVBENCH)' % DEVBENCH)


def _key():
    return json.loads((DEVBENCH / 'answer_key.json').read_text())


def _cli(*args):
    out = subprocess.run([sys.executable, '-m', 'gear_bench.cli', *args], capture_output=True, text=True,
                         cwd=REPO, timeout=900)
    assert out.returncode == 0, '%s\n%s\n%s' % (args, out.stdout[-3000:], out.stderr[-3000:])
    return out


def _bag(name):
    """The bag, made into the cache once (make_bags.py leaves existing bags alone)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    if not (CACHE / name / 'metadata.yaml').is_file():
        subprocess.run([sys.executable, str(DEVBENCH / 'make_bags.py'), str(CACHE), name], check=True,
                       capture_output=True, timeout=600)
    return str(CACHE / name)


@pytest.fixture(scope='module')
def calibrated(tmp_path_factory):
    path = tmp_path_factory.mktemp('devbench') / 'calibrated.yaml'
    out = _cli('calibrate', _bag('healthy_2load'), '--write', str(path), '--json')
    return path, json.loads(out.stdout)


def _diagnose(bag, model, *extra):
    return json.loads(_cli('diagnose', bag, '--model', str(model), '--json', *extra).stdout)


#: effect -> {answer-key name: (fitted parameter, factor to SI)}: the amplitudes judged.
AMPLITUDES = {'pinion_runout': {'amplitude_um': ('eccentricity_m', 1e-6)},
              'wheel_runout': {'amplitude_um': ('eccentricity_m', 1e-6)},
              'tooth_defect': {'severity': ('stiffness_loss', 1.0)},
              'sliding_friction': {'mu': ('friction_coefficient', 1.0)},
              'profile_error': {'amplitude_um': ('amplitudes_m[0]', 1e-6)},
              'input_shaft_compliance': {'k_s_Nm_per_rad': ('shaft_stiffness_n_m_per_rad', 1.0)}}


def _amplitudes(effect, hidden):
    """(fitted-parameter name, value in SI) of the amplitudes of the key's hidden effect."""
    for key, (param, factor) in AMPLITUDES[effect].items():
        yield param, hidden[key] * factor


def test_calibration_is_healthy_and_leaves_the_form_error_as_the_benchs_floor(calibrated):
    _, cal = calibrated
    assert cal['residual_to_floor_after'] < cal['residual_to_floor_before']
    # what the model cannot fit on this bench is kept as its discrepancy floor, not passed on as a fault
    assert cal['discrepancy'], cal['summary']
    assert cal['forms']['accelerometer.response']['determined'] is False, cal['forms']
    assert any('accelerometer.response' in w and 'not identifiable' in w for w in cal['summary'])


@pytest.mark.parametrize('name', ['healthy_2load', 'null_case', 'pinion_runout', 'wheel_runout', 'tooth_defect',
                                  'friction', 'profile_error', 'shaft_compliance'])
def test_verdict_is_the_answer_keys(calibrated, name):
    model, _ = calibrated
    entry = _key()['bags'][name]
    doc = _diagnose(_bag(name), model)
    verdict = doc['verdict']
    # a fit that makes compare's DTE error worse is never the verdict, and says why
    for c in doc['candidates']:
        if c['refined'] and c['error_after']['dte_rms_m'] > 1.05 * c['error_before']['dte_rms_m']:
            assert c['effect'] != verdict['effect'] and 'NOT a verdict' in c['evidence'], c
    if not entry['hidden_effects']:
        assert verdict['kind'] == 'no_missing_effect', verdict['text']
        return
    (effect, hidden), = entry['hidden_effects'].items()
    assert (verdict['kind'], verdict['effect']) == ('missing_effect', effect), verdict['text']
    fitted = next(c for c in doc['candidates'] if c['effect'] == effect)['parameters']
    for param, value in _amplitudes(effect, hidden):
        error = abs(fitted[param] / value - 1.0)
        assert error <= AMPLITUDE_TOLERANCE or verdict['remainder'], (param, fitted[param], value, verdict)


def test_combination_is_found_one_effect_per_round_then_nothing(calibrated, tmp_path):
    model, _ = calibrated
    bag = _bag('combo_runout_defect')
    hidden = _key()['bags']['combo_runout_defect']['hidden_effects']
    found, current = [], model
    for round_ in range(1, 4):
        written = tmp_path / ('round%d.yaml' % round_)
        doc = _diagnose(bag, current, '--write', str(written)) if round_ < 3 else _diagnose(bag, current)
        verdict = doc['verdict']
        if round_ == 3:
            assert verdict['kind'] == 'no_missing_effect', (found, verdict['text'])
            break
        assert verdict['kind'] == 'missing_effect' and verdict['effect'] in hidden, (found, verdict['text'])
        assert verdict['effect'] not in found
        found.append(verdict['effect'])
        current = written
    assert sorted(found) == sorted(hidden)


def test_condition_indicators_see_the_defect_and_the_runouts_against_the_healthy_bags():
    """`gear-bench indicators` (no model) on every bag, NA4 against the healthy two-load bag: a tooth defect
    raises FM4 and NA4 of the wheel's TSAs far above every healthy bag's; a runout raises FM0 of the DTE on
    its shaft, a wheel runout also the wheel's sideband index (bench D's runouts do not shift the contact:
    its pinion runout's sidebands stay near the healthy ones, measured)."""
    key = _key()['bags']
    reference = _bag('healthy_2load')
    ind = {}
    for name in key:
        doc = json.loads(_cli('indicators', _bag(name), '--reference', reference, '--json').stdout)
        ind[name] = [c['condition_indicators'] for c in doc['conditions']]
    healthy = [c for n in key if not key[n]['hidden_effects'] for c in ind[n]]

    def top(signal_shaft, indicator):
        return max(c[signal_shaft][indicator] for c in healthy)

    for name, bag in key.items():
        hidden = bag['hidden_effects']
        for c in ind[name]:
            if 'tooth_defect' in hidden:
                for tsa in ('dte_wheel', 'accel_wheel'):
                    assert c[tsa]['fm4'] > 5 * top(tsa, 'fm4'), (name, tsa)
                    assert c[tsa]['na4'] > 5 * top(tsa, 'na4'), (name, tsa)
            if set(hidden) == {'wheel_runout'}:
                assert c['dte_wheel']['fm0'] > 1.5 * top('dte_wheel', 'fm0'), name
                assert c['dte_wheel']['sideband_index'] > 3 * top('dte_wheel', 'sideband_index'), name
            if set(hidden) == {'pinion_runout'}:
                assert c['dte_pinion']['fm0'] > 1.3 * top('dte_pinion', 'fm0'), name
