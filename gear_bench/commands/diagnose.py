"""`gear-bench diagnose BAG [--model MODEL.yaml] [--json] [--write MODEL2.yaml]`.

Finds the physical effect the model is missing: fits every catalogue effect
the model lacks (and a recalibration of the bench values) jointly with the
nuisances that change between runs, ranks them by evidence (delta BIC) and
prints the verdict (gear_model/analysis/diagnosis.py, docs/diagnosis.md). Run it
with a model calibrated on a healthy run of the same bench
(``gear-bench calibrate``). ``--write`` saves the model with the verdict's
fix, ready for the next round.
"""
import json
import sys

from gear_bench.analysis_inputs import InputError, add_effects_dir_argument, add_window_argument, check_output, load_inputs
from gear_model.analysis.diagnosis import FIT_WHEEL_REVOLUTIONS, diagnose
from gear_model.physics.parameters import ParameterError


def add_arguments(p):
    p.add_argument('bag', metavar='BAG', help='bag directory (sqlite3 or mcap) of the bench topics')
    p.add_argument('--model', metavar='MODEL.yaml', default=None,
                   help='model file to diagnose, calibrated on a healthy run of this bench '
                        '(default: config/models/paper.yaml, uncalibrated)')
    p.add_argument('--json', action='store_true', help='print the diagnosis as JSON')
    p.add_argument('--write', metavar='MODEL2.yaml', default=None,
                   help='write the model with the verdict\'s effect (or recalibration) fitted')
    p.add_argument('--fit-wheel-revolutions', type=int, default=FIT_WHEEL_REVOLUTIONS,
                   metavar='N', help='wheel revolutions per condition used by the fits (default %(default)s)')
    p.add_argument('--workers', type=int, default=None, metavar='N',
                   help='processes the hypotheses are fitted on (default: $GEAR_BENCH_WORKERS, else the cores, '
                        'at most 2; the result does not depend on it)')
    add_window_argument(p)
    add_effects_dir_argument(p)


def _table(result):
    """Terminal table: conditions, ranked candidates, verdict."""
    lines = ['conditions (model with its nuisances fitted):']
    for c in result.conditions:
        accel = 'not compared (the accelerometer is saturated)' if c['accel_rms_error_m_s2'] is None else \
            '%.3e m/s^2 (floor %.3e m/s^2)' % (c['accel_rms_error_m_s2'], c['accel_floor_m_s2'])
        lines.append('  %6.0f rpm %6.2f N m  DTE RMS error %.3e m (floor %.3e m), accel RMS error %s, '
                     'residual / floor %.2f' % (
                         c['pinion_speed_rpm'], c['input_torque_nm'], c['dte_rms_error_m'], c['dte_floor_m'],
                         accel, c['residual_to_floor_ratio']))
    lines.append('candidates (ranked by evidence: delta BIC = chi2 removed - k ln N):')
    lines.append('  %-4s %-12s %-24s %10s %3s %12s %12s  parameters' % (
        'rank', 'kind', 'name', 'delta BIC', 'k', 'DTE before', 'DTE after'))
    for i, c in enumerate(result.candidates, 1):
        params = ', '.join('%s=%.4g%s' % (k, v, '' if c.uncertainty.get(k) is None else '+-%.2g' % c.uncertainty[k])
                           for k, v in c.parameters.items())
        after = '%12.3e' % c.error_after['dte_rms_m'] if c.refined else '%12s' % 'swept only'
        lines.append('  %-4d %-12s %-24s %10.1f %3d %12.3e %s  %s' % (
            i, c.kind, c.name, c.delta_bic, c.n_parameters, c.error_before['dte_rms_m'], after, params))
    lines.append('')
    lines.append(result.summary)
    for w in result.warnings:
        lines.append('warning: ' + w)
    return '\n'.join(lines)


def fixed_model(result):
    """The model with the verdict's fix, or None when the verdict names none."""
    name = result.verdict.get('effect')
    return next((c.model for c in result.candidates if c.name == name), None) if name else None


def run(args):
    try:
        if args.write:
            check_output(args.write, '--write')
        measurement, model, chain, model_path = load_inputs(args.bag, args.model, args.window, args.effects_dir)
        result = diagnose(measurement, model, chain, fit_wheel_revolutions=args.fit_wheel_revolutions,
                          workers=args.workers)
    except (InputError, ParameterError) as exc:
        print('gear-bench diagnose: error: %s' % exc, file=sys.stderr)
        return 2
    if args.json:
        out = {'bag': str(args.bag), 'model': model_path, 'effects': list(model.effect_names)}
        out.update(result.to_json())
        print(json.dumps(out, indent=2))
    else:
        print(_table(result))
    if args.write:
        fixed = fixed_model(result)
        if fixed is None:
            print('gear-bench diagnose: nothing written to %s: %s' % (args.write, result.verdict['text']),
                  file=sys.stderr)
            return 1
        try:
            fixed.to_yaml(args.write)
        except OSError as exc:
            print('gear-bench diagnose: error: cannot write --write %s: %s' % (args.write, exc), file=sys.stderr)
            return 2
        print('wrote %s (%s)' % (args.write, result.verdict['text']), file=sys.stderr)
    return 0
