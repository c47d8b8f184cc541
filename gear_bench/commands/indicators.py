"""`gear-bench indicators BAG [--reference HEALTHY_BAG] [--json]`: the gear condition indicators of a bag.

Per steady condition, of the DTE (encoders) and the acceleration, each shaft's TSA:
FM0, FM4, NA4, M6A, M8A, energy ratio, sideband level factor and sideband index
(:mod:`gear_model.analysis.condition_indicators`, definitions and sources in
docs/analysis.md). No model is needed. NA4 is taken against the mean residual variance
of the ``--reference`` bag's conditions (a healthy run of the same bench); without
one, against the bag's own (NA4 is then the residual's kurtosis). The gear pair is
the model file's (``--model``, default config/models/paper.yaml).
"""
import json
import os
import sys

from gear_bench.analysis_inputs import InputError, add_window_argument, load_model, parse_window
from gear_bench.bags.reader import BagError, load_measurement
from gear_model.analysis.compare import measured_condition_indicators
from gear_model.analysis.condition_indicators import INDICATOR_UNITS, SIGNAL_UNITS
from gear_model.physics.geometry import GearGeometry
from gear_model.physics.parameters import ParameterError

#: Columns of the table, in order.
COLUMNS = ('fm0', 'fm4', 'na4', 'm6a', 'm8a', 'energy_ratio', 'sideband_level_factor', 'sideband_index')


def add_arguments(p):
    p.add_argument('bag', metavar='BAG', help='bag directory (sqlite3 or mcap) of the bench topics')
    p.add_argument('--reference', metavar='HEALTHY_BAG', default=None,
                   help='a healthy run of the same bench: NA4 is taken against its residual variance')
    p.add_argument('--model', metavar='MODEL.yaml', default=None,
                   help='model file whose gear pair (tooth numbers, base radii) is used '
                        '(default: config/models/paper.yaml)')
    p.add_argument('--json', action='store_true', help='print the result as JSON (keys: docs/analysis.md)')
    add_window_argument(p)


def _measurement(path, window):
    try:
        return load_measurement(path, window_s=parse_window(window))
    except (BagError, ParameterError) as exc:
        raise InputError(str(exc)) from None
    except OSError as exc:
        raise InputError('bag %s cannot be read (%s)' % (path, exc.strerror or exc)) from None


def reference_variances(conditions):
    """``{'<signal>_<shaft>': mean residual variance}`` over a reference bag's conditions."""
    sums = {}
    for _, indicators in conditions:
        for key, values in indicators.items():
            sums.setdefault(key, []).append(values['residual_variance'])
    return {key: sum(v) / len(v) for key, v in sums.items()}


def _unit(key, indicator):
    unit = INDICATOR_UNITS[indicator]
    signal = SIGNAL_UNITS[key.split('_')[0]]
    return unit.replace('signal', signal) if 'signal' in unit else unit


def _table(doc):
    lines = ['bag %s%s' % (doc['bag'], ', NA4 against %s' % doc['reference'] if doc['reference'] else
                           ', NA4 against its own residual variance (no --reference)')]
    head = ['%-14s' % 'TSA'] + ['%12s' % c.replace('sideband_level_factor', 'SB level').replace(
        'sideband_index', 'SB index').replace('energy_ratio', 'energy ratio') for c in COLUMNS]
    for c in doc['conditions']:
        lines.append('%.0f rpm, %.2f N m (%.1f-%.1f s):' % (c['pinion_speed_rpm'], c['input_torque_nm'],
                                                          c['start_s'], c['stop_s']))
        lines.append('  ' + ' '.join(head))
        for key, values in c['condition_indicators'].items():
            lines.append('  %-14s ' % key + ' '.join('%12.4g' % values[i] for i in COLUMNS))
    lines.append('units: sideband index in m (dte) or m/s^2 (accel); the others are ratios [1]')
    lines += ['warning: ' + w for w in doc['warnings']]
    return '\n'.join(lines)


def run(args):
    try:
        model, _ = load_model(args.model)
        geometry = GearGeometry.from_parameters(model.params)
        reference = None
        if args.reference:
            reference = reference_variances(measured_condition_indicators(
                _measurement(args.reference, None), geometry))
            if not reference:
                raise InputError('--reference %s: no steady condition found in it; give a healthy run with at '
                                 'least one steady speed and load' % args.reference)
        measurement = _measurement(args.bag, args.window)
        conditions = measured_condition_indicators(measurement, geometry, reference)
    except (InputError, ParameterError, FloatingPointError) as exc:
        print('gear-bench indicators: error: %s' % exc, file=sys.stderr)
        return 2
    doc = {'bag': os.path.abspath(args.bag),
           'reference': os.path.abspath(args.reference) if args.reference else None,
           'units': {key: {i: _unit(key, i) for i in INDICATOR_UNITS} for key in
                     ('dte_pinion', 'dte_wheel', 'accel_pinion', 'accel_wheel')},
           'conditions': [{'pinion_speed_rpm': seg.pinion_speed_rpm, 'input_torque_nm': seg.input_torque_nm,
                           'start_s': seg.start_s, 'stop_s': seg.stop_s, 'condition_indicators': ind}
                          for seg, ind in conditions],
           'warnings': list(measurement.warnings)}
    print(json.dumps(doc, indent=2) if args.json else _table(doc))
    return 0
