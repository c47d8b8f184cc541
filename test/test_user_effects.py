"""Effects from outside the package: files, directories, model files, entry points, the contract,
the surface apply(spec) may use, and the effects / new-effect commands (docs/effects.md)."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from gear_model import effects
from gear_model.analysis.compare import default_model_path
from gear_model.effects import EffectError
from gear_model.physics.model import EffectSurface, GearPairModel
from gear_model.physics.parameters import ParameterError

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(REPO, 'docs', 'examples', 'effects')
OVALITY = os.path.join(EXAMPLES, 'wheel_ovality.py')
BASE = GearPairModel.from_yaml(default_model_path())

GOOD = '''
import math
from gear_model.effects import Effect, EffectParameter


class {cls}(Effect):
    """A test effect."""
    name = '{name}'
    equations = ('Eq. 27',)
    enters = 'excitation'
    parameters = {{'amplitude_m': EffectParameter('m', 0.0, 0.0, 1e-3, 'amplitude', search=(1e-6, 1e-4))}}
    signature = 'DTE at 3 x the pinion order'
    signature_orders = (('pinion_order', 3),)
    load_scaling = 'none'

    def apply(self, spec):
{body}
'''


def write_effect(tmp_path, name, body='        spec.add_transmission_error("pinion", 3.0, self.params["amplitude_m"], 0.0)',
                 cls='TestEffect', text=None):
    path = tmp_path / (name + '.py')
    path.write_text(text if text is not None else GOOD.format(cls=cls, name=name, body=body))
    return str(path)


def cli(*args, env=None, cwd=None):
    return subprocess.run([sys.executable, '-m', 'gear_bench.cli', *args], capture_output=True, text=True,
                          cwd=cwd or REPO, env=env, timeout=300)


# ------------------------------------------------------------------ loading

def test_an_effect_file_registers_and_enters_the_plant():
    assert effects.load_file(OVALITY) == ('wheel_ovality',)
    assert effects.load_file(OVALITY) == ('wheel_ovality',)          # a second load is a no-op
    assert effects.origin('wheel_ovality').startswith('file %s:' % OVALITY)
    assert list(effects.registered())[-1] == 'wheel_ovality' or 'wheel_ovality' in effects.registered()
    spec = BASE.with_effect('wheel_ovality', amplitude_m=2e-5, phase_rad=0.8).build_spec(5.0, 600.0)
    (term,) = [t for t in spec.transmission_error if t.source == 'wheel_ovality']
    assert (term.angle, term.multiplier, term.amplitude_drive_m, term.shifts_contact) == ('wheel', 2.0, 2e-5, True)
    theta2 = np.linspace(0, 2 * np.pi, 7)
    np.testing.assert_allclose(spec.transmission_error_m(0 * theta2, theta2) - BASE.build_spec(
        5.0, 600.0).transmission_error_m(0 * theta2, theta2), 2e-5 * np.sin(2 * theta2 + 0.8), atol=1e-12)


def test_model_file_names_its_effect_files_relative_to_itself(tmp_path):
    model_file = tmp_path / 'model.yaml'
    model_file.write_text('gear_pair: %s\neffect_files: [%s]\neffects:\n  wheel_ovality: {amplitude_m: 1.0e-5}\n' % (
        os.path.join(REPO, 'config', 'gear_pair.yaml'), os.path.relpath(OVALITY, tmp_path)))
    model = GearPairModel.from_yaml(str(model_file))
    assert model.effect('wheel_ovality').params['amplitude_m'] == 1e-5
    out = tmp_path / 'sub'
    out.mkdir()
    model.to_yaml(str(out / 'again.yaml'))
    again = GearPairModel.from_yaml(str(out / 'again.yaml'))
    assert again.effect_names == model.effect_names
    assert (out / 'again.yaml').read_text().count('wheel_ovality.py') == 1
    bad = tmp_path / 'bad.yaml'
    bad.write_text('effect_files: [nowhere.py]\n')
    with pytest.raises(ParameterError, match=r'effect_files\[0\].*no file at'):
        GearPairModel.from_yaml(str(bad))


def test_a_directory_loads_every_effect_file_but_tests(tmp_path):
    write_effect(tmp_path, 'dir_effect_a', cls='A')
    write_effect(tmp_path, 'test_dir_effect_b', cls='B', text='raise RuntimeError("a test file, not loaded")')
    (tmp_path / '_private.py').write_text('raise RuntimeError("not loaded")')
    assert effects.load_dir(str(tmp_path)) == ('dir_effect_a',)
    with pytest.raises(EffectError, match='an existing directory'):
        effects.load_dir(str(tmp_path / 'missing'))


# ------------------------------------------------------------------ errors name the file and line

def test_a_file_that_does_not_import_is_named_with_its_line(tmp_path):
    path = write_effect(tmp_path, 'broken_syntax', text='x = 1\ndef f(:\n')
    with pytest.raises(EffectError, match=r'broken_syntax.py:2.*does not import'):
        effects.load_file(path)
    path = write_effect(tmp_path, 'broken_import', text='import math\n\nimport no_such_module_here\n')
    with pytest.raises(EffectError, match=r'broken_import.py:3.*No module named'):
        effects.load_file(path)
    path = write_effect(tmp_path, 'no_effect', text='X = 1\n')
    with pytest.raises(EffectError, match='defines no subclass'):
        effects.load_file(path)


def test_a_name_clash_with_the_catalogue_is_refused(tmp_path):
    path = write_effect(tmp_path, 'pinion_runout', cls='MyRunout')
    with pytest.raises(EffectError, match=r'pinion_runout.py:\d+.*taken by catalogue: gear_model/effects/'
                                          r'pinion_runout.py'):
        effects.load_file(path)
    assert effects.origin('pinion_runout').startswith('catalogue')


@pytest.mark.parametrize('change, message', [
    ("parameters = {'amplitude': EffectParameter('m', 0.0, 0.0, 1.0, 'x')}", "must end in '_m'"),
    ("parameters = {'amplitude_m': EffectParameter('m', 2.0, 0.0, 1.0, 'x')}", 'default 2.0 outside'),
    ("parameters = {'amplitude_m': EffectParameter('m', 0.0, 0.0, 1.0, 'x', search=(0.5, 2.0))}",
     'search .* inside'),
    ("enters = 'magic'", "enters 'magic'"),
    ("signature_orders = (('shaft', 3),)", 'signature_orders entry'),
    ("signature_orders = (('wheel_order', 0),)", 'signature_orders entry'),
    ("load_scaling = 'quadratic'", "load_scaling 'quadratic'"),
    ("mesh_switch = 'temperature_softening'", 'only catalogue effects switch'),
    ("equations = ()", 'equations'),
    ("name = 'Bad Name'", 'lower-case Python identifier'),
])
def test_a_class_that_breaks_the_contract_is_refused_naming_the_field(tmp_path, change, message):
    name = 'contract_%d' % abs(hash(change))
    text = GOOD.format(cls='C', name=name, body='        pass').replace(
        "    load_scaling = 'none'\n", "    load_scaling = 'none'\n    %s\n" % change)
    path = write_effect(tmp_path, name, text=text)
    with pytest.raises(EffectError, match=r'%s.py:\d+.*Effect contract.*%s' % (name, message)):
        effects.load_file(path)


def test_without_apply_is_refused(tmp_path):
    text = GOOD.format(cls='C', name='no_apply', body='        pass').replace(
        '    def apply(self, spec):\n        pass\n', '')
    with pytest.raises(EffectError, match=r'apply\(self, spec\): not implemented'):
        effects.load_file(write_effect(tmp_path, 'no_apply', text=text))


@pytest.mark.parametrize('name, body, message', [
    ('fails_in_apply', '        x = 1\n        raise KeyError("oops")',
     r'fails_in_apply.py:\d+.*apply\(spec\) failed: KeyError'),
    ('writes_in_place', '        spec.wheel_tooth_factor[0] = 0.5', r'read-only: assign a modified copy'),
    ('reaches_past', '        spec.params = None', r'spec.params cannot be assigned'),
    ('reads_past', '        spec.freeze()', r'spec.freeze is not part of the effect surface'),
])
def test_a_failing_apply_is_named_with_its_line_not_a_kernel_traceback(tmp_path, name, body, message):
    effects.load_file(write_effect(tmp_path, name, body=body, cls='F'))
    model = BASE.with_effect(name, amplitude_m=1e-5)
    with pytest.raises(EffectError, match=message) as info:
        model.build_spec(5.0, 600.0)
    assert str(tmp_path) in info.value.field


@pytest.mark.parametrize('name, body, field', [
    ('nan_friction', '        spec.friction_coefficient = float("nan")', 'spec.friction_coefficient'),
    ('short_table', '        spec.pair_stiffness_n_m = spec.pair_stiffness_n_m[:10]', 'spec.pair_stiffness_n_m'),
    ('negative_factor', '        spec.wheel_tooth_factor = -spec.wheel_tooth_factor', 'spec.wheel_tooth_factor'),
    ('nan_error', '        spec.add_transmission_error("wheel", 2.0, float("inf"), 0.0)', 'amplitude_drive_m'),
])
def test_a_bad_value_written_by_an_effect_is_refused_naming_the_field(tmp_path, name, body, field):
    effects.load_file(write_effect(tmp_path, name, body=body, cls='V'))
    with pytest.raises(ParameterError, match='effect %s: .*%s' % (name, field)):
        BASE.with_effect(name, amplitude_m=1e-5).build_spec(5.0, 600.0)


# ------------------------------------------------------------------ the catalogue keeps to the surface

NON_DEFAULT = {'tooth_defect': {'wheel_tooth': 3, 'stiffness_loss': 0.4},
               'profile_error': {'amplitudes_m': (3e-6, 2e-6), 'phases_rad': (0.1, 0.2)},
               'sliding_friction': {'friction_coefficient': 0.25},
               'static_transmission_error': {'amplitude_m': 1e-6}}


@pytest.mark.parametrize('name', effects.CATALOGUE)
def test_every_catalogue_effect_uses_only_the_effect_surface(name):
    """Its apply() runs on an EffectSurface, which raises on anything outside the surface."""
    cls = effects.get(name)
    assert effects.base.contract_problems(cls, catalogue=True) == []
    model = BASE if name in BASE.effect_names else BASE.with_effect(name, **NON_DEFAULT.get(name, {}))
    if 'backlash' not in model.effect_names:
        model = model.with_effect('backlash')
    spec = model.build_spec(5.0, 600.0)
    assert name in spec.effects


def test_the_surface_is_the_one_docs_effects_md_documents():
    with open(os.path.join(REPO, 'docs', 'effects.md'), encoding='utf-8') as fh:
        doc = fh.read()
    for name in EffectSurface.READABLE + tuple(EffectSurface.WRITABLE) + EffectSurface.METHODS:
        assert '`%s`' % name in doc, name


# ------------------------------------------------------------------ entry points and commands

def test_entry_point_effects_are_listed_and_a_broken_one_is_named(tmp_path):
    site = tmp_path / 'site'
    (site / 'myfx-0.1.dist-info').mkdir(parents=True)
    (site / 'myfx-0.1.dist-info' / 'METADATA').write_text('Metadata-Version: 2.1\nName: myfx\nVersion: 0.1\n')
    (site / 'myfx-0.1.dist-info' / 'entry_points.txt').write_text('[gear_bench.effects]\nmy_fx = myfx\n')
    write_effect(site, 'myfx', cls='MyFx', text=GOOD.format(cls='MyFx', name='pinion_lobing', body='        pass'))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), REPO]))
    out = cli('effects', '--json', env=env)
    assert out.returncode == 0, out.stderr
    entry = {e['name']: e for e in json.loads(out.stdout)}['pinion_lobing']
    assert entry['origin'].startswith('entry point my_fx = myfx') and entry['parameters']['amplitude_m'][
        'search'] == [1e-6, 1e-4]
    (site / 'myfx.py').write_text('import math\nraise ImportError("missing dependency of the plug-in")\n')
    out = cli('effects', env=env)
    assert out.returncode == 2 and 'myfx.py:2' in out.stderr and 'missing dependency' in out.stderr
    assert 'Traceback' not in out.stderr


def test_effects_command_lists_catalogue_and_user_effects():
    out = cli('effects', '--effects-dir', EXAMPLES, '--json')
    assert out.returncode == 0, out.stderr
    entries = {e['name']: e for e in json.loads(out.stdout)}
    assert set(effects.CATALOGUE) | {'wheel_ovality'} <= set(entries)
    ov = entries['wheel_ovality']
    assert ov['origin'].startswith('file ' + OVALITY) and ov['signature_orders'] == [['wheel_order', 2],
                                                                                   ['mesh_sideband', 'wheel', 2]]
    assert ov['parameters']['amplitude_m'] == {'unit': 'm', 'default': 0.0, 'range': [0.0, 1e-3],
                                               'description': ov['parameters']['amplitude_m']['description'],
                                               'integer': False, 'max_length': 0, 'search': [2e-6, 1e-4],
                                               'form': False, 'prior': None}
    text = cli('effects', '--effects-dir', EXAMPLES).stdout
    assert 'wheel_ovality' in text and 'signature orders: wheel_order 2, mesh_sideband wheel 2' in text
    bad = cli('effects', '--effects-dir', '/nonexistent')
    assert bad.returncode == 2 and '--effects-dir' in bad.stderr


@pytest.mark.parametrize('kind', ['excitation'] + [pytest.param(k, marks=pytest.mark.slow)      # one in the quick tier
                                  for k in ('stiffness', 'force', 'dof', 'backlash')])
def test_new_effect_template_loads_runs_changes_nothing_and_passes_its_test(tmp_path, kind):
    name = 'my_%s_effect' % kind
    out = cli('new-effect', name, '--kind', kind, '--dir', str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert sorted(os.listdir(tmp_path)) == sorted([name + '.py', 'test_%s.py' % name])
    listed = cli('effects', '--effects-dir', str(tmp_path), '--json')
    assert {e['name']: e['enters'] for e in json.loads(listed.stdout)}[name] == kind
    tests = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', str(tmp_path)],
                           capture_output=True, text=True, cwd=str(tmp_path), timeout=300,
                           env=dict(os.environ, PYTHONPATH=REPO))
    assert tests.returncode == 0 and '2 passed' in tests.stdout, tests.stdout + tests.stderr
    again = cli('new-effect', name, '--dir', str(tmp_path))
    assert again.returncode == 2 and 'exists already' in again.stderr
    taken = cli('new-effect', 'pinion_runout', '--dir', str(tmp_path))
    assert taken.returncode == 2 and 'taken by catalogue' in taken.stderr


def test_up_passes_effects_dirs_to_the_plant_and_the_predictor(tmp_path):
    from gear_bench.launcher import Bench, BenchError
    bench = Bench(scenario=os.path.join(REPO, 'docs', 'examples', 'wheel_ovality', 'hidden_ovality.yaml'),
                  predictor=default_model_path(), effects_dirs=[EXAMPLES], log_dir=str(tmp_path))
    assert bench.node_parameters('gear_pair')['effects_dirs'] == EXAMPLES
    assert bench.node_parameters('predictor')['effects_dirs'] == EXAMPLES
    assert 'effects_dirs' not in bench.node_parameters('encoders')
    with pytest.raises(BenchError, match='--effects-dir.*an existing directory'):
        Bench(effects_dirs=[str(tmp_path / 'missing')], log_dir=str(tmp_path))
    assert math.isfinite(bench.duration_s)
