"""`gear-bench new-effect NAME [--kind excitation|stiffness|force|dof|backlash] [--dir DIR]`.

Writes ``DIR/NAME.py``, an Effect subclass with its parameters, ``apply`` and
signature declared and each field commented, and ``DIR/test_NAME.py``, a
pytest stub. As written the effect loads and runs and changes nothing (its
amplitude defaults to zero); fill in the physics, then use it with
``--effects-dir DIR`` or a model's ``effect_files`` (docs/effects.md).
"""
import os
import sys

from gear_model import effects

KINDS = ('excitation', 'stiffness', 'force', 'dof', 'backlash')

HEADER = '''"""Effect ``{name}``: <one line: what physical effect, on which gear>.

Written by ``gear-bench new-effect {name} --kind {kind}``: as written it changes
nothing (amplitude 0). Replace every <...> and the body of apply().
"""
import math

from gear_model.effects import Effect, EffectParameter


class {cls}(Effect):
    """<The physics in a few lines: the equation, with references (paper equation
    numbers or the literature), and the signature it leaves in measurements.>"""

    # registry key: what a model YAML writes under effects:, and --add uses
    name = '{name}'
    # paper equation numbers or literature references it implements (at least one)
    equations = ('<e.g. Eq. 27 (e(t) term); Smith, Gear Noise and Vibration, ch. 4>',)
    # how it enters the model: one of stiffness, excitation, force, dof, backlash
    enters = '{kind}'
    # parameters: the name ends in its SI unit (eccentricity_m, phase_rad; '-' = none);
    # EffectParameter(unit, default, low, high, description, search=(low, high)):
    # default inside [low, high]; search = the realistic range the diagnosis fits it on
    parameters = {{
{parameters}
    }}
    # the trace it leaves in the DTE and the acceleration, in words (shown by diagnose)
    signature = '{signature}'
    # machine-readable signature: ('pinion_order', n), ('wheel_order', n), ('mesh_order', k),
    # ('mesh_sideband', 'pinion' | 'wheel', n), ('resonance', name)
    signature_orders = {orders}
    # how its signature scales with the transmitted load: none, linear, inverse, sublinear, superlinear
    load_scaling = '{scaling}'

    def apply(self, spec):
        """Write the effect into ``spec`` (the PlantSpec's effect surface, docs/effects.md)."""
{apply}


EFFECT = {cls}
'''

BODIES = {
    'excitation': dict(
        parameters="""        'amplitude_m': EffectParameter('m', 0.0, 0.0, 1e-3, 'amplitude of the transmission error',
                                       search=(1e-6, 5e-5)),
        'phase_rad': EffectParameter('rad', 0.0, -2 * math.pi, 2 * math.pi, 'phase on the driving flank'),""",
        signature='a load-independent DTE at 2 x the wheel order',
        orders="(('wheel_order', 2),)", scaling='none',
        apply="""        amplitude, phase = self.params['amplitude_m'], self.params['phase_rad']
        if amplitude > 0.0:
            # e = amplitude sin(2 theta2 + phase) on both flanks; 'pinion' for theta1, multiplier = shaft order
            spec.add_transmission_error('wheel', 2.0, amplitude, phase)"""),
    'stiffness': dict(
        parameters="""        'stiffness_loss': EffectParameter('-', 0.0, 0.0, 0.95,
                                          'fraction of the pair stiffness lost at the end of engagement',
                                          search=(0.02, 0.5)),""",
        signature='a load-proportional change of the mesh harmonics',
        orders="(('mesh_order', 1), ('mesh_order', 2))", scaling='linear',
        apply="""        loss = self.params['stiffness_loss']
        if loss > 0.0:
            # one tooth pair's stiffness vs pinion angle from its start of contact (read-only: assign a copy)
            shape = spec.pair_angle_rad / spec.engagement_rad
            spec.pair_stiffness_n_m = spec.pair_stiffness_n_m * (1.0 - loss * shape)"""),
    'force': dict(
        parameters="""        'extra_friction_coefficient': EffectParameter('-', 0.0, 0.0, 0.5,
                                                      'friction coefficient added on the driving flank',
                                                      search=(0.02, 0.3)),""",
        signature='a load-proportional change of the first mesh harmonics and an input/output torque loss',
        orders="(('mesh_order', 1), ('mesh_order', 2), ('mesh_order', 3))", scaling='linear',
        apply="""        extra = self.params['extra_friction_coefficient']
        if extra > 0.0:
            spec.friction_coefficient = min(spec.friction_coefficient + extra, 1.0)"""),
    'dof': dict(
        parameters="""        'motor_inertia_kg_m2': EffectParameter('kg m^2', 0.0, 0.0, 1.0,
                                               'inertia behind the input shaft (0 = rigid shaft)',
                                               search=(3e-4, 3e-2)),
        'shaft_stiffness_n_m_per_rad': EffectParameter('N m/rad', 2.0e3, 1.0, 1e7,
                                                       'torsional stiffness of the input shaft',
                                                       search=(2e2, 2e5)),""",
        signature='a new torsional resonance of the input shaft that amplifies the mesh harmonics near it',
        orders="(('resonance', 'input_shaft'),)", scaling='linear',
        apply="""        inertia = self.params['motor_inertia_kg_m2']
        if inertia > 0.0:
            spec.motor_inertia_kg_m2 = inertia
            spec.shaft_stiffness_n_m_per_rad = self.params['shaft_stiffness_n_m_per_rad']
            spec.shaft_damping_n_m_s_per_rad = 0.0"""),
    'backlash': dict(
        parameters="""        'extra_backlash_m': EffectParameter('m', 0.0, 0.0, 1e-3, 'backlash added to the design backlash',
                                            search=(5e-6, 2e-4)),""",
        signature='more tooth separation under light load: impacts, a DC shift of the DTE',
        orders="(('mesh_order', 0),)", scaling='inverse',
        apply="""        extra = self.params['extra_backlash_m']
        if extra > 0.0 and spec.backlash_enabled:
            spec.design_backlash_m = spec.design_backlash_m + extra"""),
}

TEST = '''"""Tests of the user effect ``{name}`` (written by gear-bench new-effect; extend them)."""
import os

import numpy as np

from gear_model import effects
from gear_model.physics.model import GearPairModel
from gear_model.analysis.compare import default_model_path

HERE = os.path.dirname(os.path.abspath(__file__))


def _model():
    """The paper's model with this directory's effect registered."""
    effects.load_file(os.path.join(HERE, '{name}.py'))
    return GearPairModel.from_yaml(default_model_path())


def _spec_arrays(spec):
    return (spec.pair_stiffness_n_m, spec.pinion_tooth_factor, spec.wheel_tooth_factor,
            spec.friction_coefficient, spec.half_backlash_m, spec.motor_inertia_kg_m2,
            [(t.angle, t.multiplier, t.amplitude_drive_m) for t in spec.transmission_error])


def test_defaults_change_nothing():
    base = _model()
    spec = base.with_effect('{name}').build_spec(5.0, 600.0)
    ref = base.build_spec(5.0, 600.0)
    for a, b in zip(_spec_arrays(spec), _spec_arrays(ref)):
        np.testing.assert_array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object))


def test_a_nonzero_value_changes_the_plant():
    base = _model()
    ref = base.build_spec(5.0, 600.0)
    name, decl = next(iter(effects.get('{name}').parameters.items()))
    value = decl.search[0] if decl.search else decl.high
    spec = base.with_effect('{name}', **{{name: value}}).build_spec(5.0, 600.0)
    changed = [not np.array_equal(np.asarray(a, dtype=object), np.asarray(b, dtype=object))
               for a, b in zip(_spec_arrays(spec), _spec_arrays(ref))]
    assert any(changed)
'''


def add_arguments(p):
    p.add_argument('name', metavar='NAME', help='effect name: a lower-case Python identifier, e.g. wheel_ovality')
    p.add_argument('--kind', choices=KINDS, default='excitation',
                   help='how the effect enters the model (default %(default)s)')
    p.add_argument('--dir', default='.', metavar='DIR', help='directory to write NAME.py and test_NAME.py into')


def run(args):
    name = args.name
    if not name.isidentifier() or name != name.lower():
        print('gear-bench new-effect: error: NAME %r: a lower-case Python identifier, e.g. wheel_ovality' % name,
              file=sys.stderr)
        return 2
    if name in effects.registered():
        print('gear-bench new-effect: error: NAME %r is taken by %s; choose another name'
              % (name, effects.origin(name)), file=sys.stderr)
        return 2
    if not os.path.isdir(args.dir):
        print('gear-bench new-effect: error: --dir %s: no such directory; create it first' % args.dir,
              file=sys.stderr)
        return 2
    files = {os.path.join(args.dir, name + '.py'): HEADER.format(
                 name=name, kind=args.kind, cls=''.join(w.capitalize() for w in name.split('_')),
                 **BODIES[args.kind]),
             os.path.join(args.dir, 'test_%s.py' % name): TEST.format(name=name)}
    existing = [f for f in files if os.path.exists(f)]
    if existing:
        print('gear-bench new-effect: error: %s exists already; nothing written' % existing[0], file=sys.stderr)
        return 2
    for path, text in files.items():
        with open(path, 'w', encoding='utf-8') as fh:
            fh.write(text)
        print('wrote %s' % path)
    print('next: fill in the physics, run pytest %s, then use --effects-dir %s' % (
        os.path.join(args.dir, 'test_%s.py' % name), args.dir))
    return 0
