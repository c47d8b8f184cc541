"""`gear-bench calibrate BAG [--model M.yaml] --write M_cal.yaml [--json]`.

Fits the ASSUMED bench values (gear-body radii, inertias, damping, POM
modulus, backlash) and the measurement chain (accelerometer path, torque
meters' offsets and spans) to a run of the healthy pair, each on its
documented prior (gear_model/analysis/calibration.py, docs/diagnosis.md), and writes
the calibrated model file: ``overrides`` with the fitted values,
``sensors`` with the fitted chain and a ``calibration`` section (estimates,
uncertainties, the model's remaining error) that ``diagnose`` reads.
"""
import json
import os
import sys

from gear_bench.analysis_inputs import InputError, add_effects_dir_argument, add_window_argument, check_output, load_inputs
from gear_model.analysis.calibration import calibrate
from gear_model.physics.parameters import ParameterError


def add_arguments(p):
    p.add_argument('bag', metavar='BAG', help='bag directory of a run of the healthy pair (one or more loads)')
    p.add_argument('--model', metavar='MODEL.yaml', default=None,
                   help='model to calibrate (default: config/models/paper.yaml)')
    p.add_argument('--write', metavar='M_cal.yaml', required=True, help='the calibrated model file to write')
    p.add_argument('--json', action='store_true', help='print the calibration as JSON')
    add_window_argument(p)
    add_effects_dir_argument(p)


def _table(cal):
    lines = ['%-44s %12s %12s %12s  %s' % ('parameter', 'prior', 'estimate', '1-sigma', 'status')]
    for e in cal.estimates:
        status = ('identified' if e['identified'] else 'weakly identified (%.0f %% of the prior sd)' % (
            100 * e['sd_ratio']) if e['fitted'] else 'not identifiable by this bag')
        lines.append('%-44s %12.5g %12.5g %12s  %s' % (
            '%s [%s]' % (e['key'], e['unit']), e['prior'], e['value'],
            '-' if e['uncertainty'] is None else '%.3g' % e['uncertainty'], status))
    lines.append('')
    lines += cal.summary
    return '\n'.join(lines)


def run(args):
    try:
        check_output(args.write, '--write')
        measurement, model, chain, model_path = load_inputs(args.bag, args.model, args.window, args.effects_dir)
        cal = calibrate(measurement, model, chain)
    except InputError as exc:
        print('gear-bench calibrate: error: %s' % exc, file=sys.stderr)
        return 2
    except ParameterError as exc:
        print('gear-bench calibrate: error: %s' % exc, file=sys.stderr)
        return 2
    calibrated = cal.calibrated_model()
    calibrated.calibration['bag'] = os.path.abspath(args.bag)
    calibrated.calibration['model'] = os.path.abspath(model_path)
    try:
        calibrated.to_yaml(args.write)
    except OSError as exc:
        print('gear-bench calibrate: error: cannot write --write %s: %s' % (args.write, exc.strerror or exc),
              file=sys.stderr)
        return 2
    if args.json:
        out = {'bag': os.path.abspath(args.bag), 'model': os.path.abspath(model_path), 'written': args.write,
               'chain': chain.source, 'warnings': list(measurement.warnings)}
        out.update(cal.to_json())
        print(json.dumps(out, indent=2, default=float))
    else:
        print(_table(cal))
        for w in measurement.warnings:
            print('warning: ' + w)
    print('wrote %s' % args.write, file=sys.stderr)
    return 0
