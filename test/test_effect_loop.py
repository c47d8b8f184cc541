"""The whole loop of docs/effects.md, through the CLI as a user runs it (issue 9 item 6).

A bench whose bench values are not the model's (docs/examples/wheel_ovality/)
runs healthy and with an oval moulded POM wheel, an effect the catalogue
lacks, which the plant loads from the user file docs/examples/effects/
wheel_ovality.py (written from the new-effect template). The model is
calibrated on the healthy run; `diagnose` says `unexplained` and points at
2 x the wheel order, load-independent; with `--effects-dir` it ranks
wheel_ovality first with the hidden values; the next round finds nothing;
`compare --add` shows the error fall to the floor. Real bench nodes in
separate processes (gear-bench up, lockstep), the analysis sees the bags only.
"""
import json
import os
import subprocess
import sys

import pytest
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLE = os.path.join(REPO, 'docs', 'examples', 'wheel_ovality')
EFFECTS_DIR = os.path.join(REPO, 'docs', 'examples', 'effects')


def gear_bench(*args, timeout=600):
    out = subprocess.run([sys.executable, '-m', 'gear_bench.cli', *args], capture_output=True, text=True,
                         cwd=REPO, timeout=timeout)
    return out


def run_ok(*args):
    out = gear_bench(*args)
    assert out.returncode == 0, '%s\n%s\n%s' % (args, out.stdout[-3000:], out.stderr[-3000:])
    return out


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    d = tmp_path_factory.mktemp('loop')
    run_ok('up', '--scenario', os.path.join(EXAMPLE, 'healthy.yaml'), '--speed-up', 'max',
           '--record', str(d / 'healthy'))
    run_ok('calibrate', str(d / 'healthy'), '--write', str(d / 'calibrated.yaml'))
    run_ok('up', '--scenario', os.path.join(EXAMPLE, 'hidden_ovality.yaml'), '--speed-up', 'max',
           '--record', str(d / 'ovality'))
    return d


def hidden():
    with open(os.path.join(EXAMPLE, 'hidden_ovality.yaml'), encoding='utf-8') as fh:
        return yaml.safe_load(fh)['scenario']['plant']['hidden_effects']['wheel_ovality']


def test_the_example_effect_was_written_from_the_template():
    with open(os.path.join(EFFECTS_DIR, 'wheel_ovality.py'), encoding='utf-8') as fh:
        text = fh.read()
    assert 'Written by ``gear-bench new-effect wheel_ovality --kind excitation``' in text
    assert os.path.isfile(os.path.join(EFFECTS_DIR, 'test_wheel_ovality.py'))


def test_catalogue_diagnosis_is_unexplained_and_points_at_two_per_wheel_revolution(loop):
    out = run_ok('diagnose', str(loop / 'ovality'), '--model', str(loop / 'calibrated.yaml'), '--json')
    doc = json.loads(out.stdout)
    verdict = doc['verdict']
    assert verdict['kind'] == 'unexplained', verdict['text']
    first = verdict['where']['families'][0]
    assert (first['family'], first['shaft'], first['order']) == ('wheel order 2', 'wheel', 2)
    assert first['share_of_excess'] > 0.9
    assert max(first['parts'], key=first['parts'].get) == '2 x f_wheel'
    assert first['load']['class'] == 'independent of load', first['load']
    assert first['seen_by'] != 'acceleration only'
    assert any('load-independent error at 2 x the wheel order' in h and 'ovality' in h for h in verdict['hints'])
    assert any('wheel order 2: no registered effect declares this signature' in h for h in verdict['hints'])
    assert 'Where: wheel order 2' in verdict['text']


def test_with_the_user_effect_it_ranks_first_with_the_hidden_values_and_the_error_falls(loop):
    truth = hidden()
    out = run_ok('diagnose', str(loop / 'ovality'), '--model', str(loop / 'calibrated.yaml'),
                 '--effects-dir', EFFECTS_DIR, '--json', '--write', str(loop / 'round1.yaml'))
    doc = json.loads(out.stdout)
    assert (doc['verdict']['kind'], doc['verdict']['effect']) == ('missing_effect', 'wheel_ovality'), doc['verdict']
    assert doc['verdict']['explained_fraction'] > 0.9 and not doc['verdict']['remainder'], doc['verdict']
    best = doc['candidates'][0]
    assert best['effect'] == 'wheel_ovality'
    amp, sd = best['parameters']['amplitude_m'], best['uncertainty']['amplitude_m']
    assert abs(amp - truth['amplitude_m']) < max(3 * sd, 0.05 * truth['amplitude_m']), (amp, sd)
    assert abs(best['parameters']['phase_rad'] - truth['phase_rad']) < 0.1
    # the written model names the user file and diagnoses clean in the next round
    with open(loop / 'round1.yaml', encoding='utf-8') as fh:
        written = yaml.safe_load(fh)
    assert [os.path.basename(f) for f in written['effect_files']] == ['wheel_ovality.py']
    again = json.loads(run_ok('diagnose', str(loop / 'ovality'), '--model', str(loop / 'round1.yaml'),
                              '--json').stdout)
    assert again['verdict']['kind'] == 'no_missing_effect', again['verdict']['text']
    # compare --add: the error history falls to the floor
    add = 'wheel_ovality=amplitude_m=%r,phase_rad=%r' % (amp, best['parameters']['phase_rad'])
    cmp = json.loads(run_ok('compare', str(loop / 'ovality'), '--model', str(loop / 'calibrated.yaml'),
                            '--effects-dir', EFFECTS_DIR, '--add', add, '--json').stdout)
    before, after = (row['dte_rms_error_m'] for row in cmp['history'])
    assert after < 0.05 * before
    for condition in cmp['conditions']:
        assert condition['dte_rms_error_m'] <= 2 * condition['floor_dte_residual_rms_m'], condition


def test_without_the_effect_file_the_user_effect_is_unknown_with_the_fix_named(loop):
    out = gear_bench('compare', str(loop / 'ovality'), '--model', str(loop / 'calibrated.yaml'),
                     '--add', 'wheel_ovality=amplitude_m=2e-5')
    assert out.returncode == 2
    assert 'unknown effect' in out.stderr and '--effects-dir' in out.stderr and 'Traceback' not in out.stderr
