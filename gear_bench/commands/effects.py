"""`gear-bench effects [--effects-dir DIR]... [--json]`: every effect the model can switch on.

Lists the catalogue's effects and those from outside it (``--effects-dir``,
the ``gear_bench.effects`` entry points) with their parameters (unit, valid
range, search range), equations, entry kind, signature orders, load scaling
and origin (gear_model/effects/, docs/effects.md).
"""
import json
import sys

from gear_bench.analysis_inputs import InputError, add_effects_dir_argument, load_effects
from gear_model import effects
from gear_model.physics.parameters import ParameterError


def add_arguments(p):
    add_effects_dir_argument(p)
    p.add_argument('--json', action='store_true', help='print the list as JSON')


def _range(values):
    return '[%g, %g]' % tuple(values)


def _text(entries):
    lines = []
    for e in entries:
        lines.append('%s  (%s%s; enters: %s; load scaling: %s)' % (
            e['name'], 'paper, ' if e['paper'] else '', e['origin'], e['enters'], e['load_scaling']))
        lines.append('  equations: %s' % '; '.join(e['equations']))
        for name, p in e['parameters'].items():
            lines.append('  %-30s %-8s default %-14s valid %-22s search %s%s' % (
                name, p['unit'], 'gear_pair.yaml' if p['default'] is None else p['default'], _range(p['range']),
                'valid range' if p['search'] is None else _range(p['search']),
                '  (list of up to %d)' % p['max_length'] if p['max_length'] else ''))
        lines.append('  signature: %s' % e['signature'])
        lines.append('  signature orders: %s' % ', '.join(' '.join(str(x) for x in o) for o in e['signature_orders']))
        lines.append('')
    return '\n'.join(lines)


def run(args):
    try:
        load_effects(args.effects_dir)
        entries = effects.catalogue()
    except (InputError, ParameterError) as exc:
        print('gear-bench effects: error: %s' % exc, file=sys.stderr)
        return 2
    print(json.dumps(entries, indent=2, default=str) if args.json else _text(entries))
    return 0
