"""`gear-bench demo`: the bench demo, end to end, on a bench the model was not made from.

1. Bring up the whole bench (real nodes in separate processes) with a
   scenario of *another* bench of the design (``other_bench``: its shaft
   radii, inertias and backlash are not the ones config/gear_pair.yaml
   assumes), healthy, and record a bag with the project's recorder.
2. Calibrate the paper model on that healthy run (``gear-bench calibrate``):
   the ASSUMED bench values and the sensor chain fitted, with uncertainties.
3. Run the same bench with a hidden effect (``other_bench_hidden_runout``)
   and record it.
4. Compare the faulty bag with the calibrated model, diagnose (fit every
   catalogue effect jointly with the nuisances, rank them by evidence), add
   the verdict's effect; repeat until "no missing effect" (at most
   ``--rounds``).
5. Print and write the history of the error as effects are added, the reports
   with plots, and finally the scenarios' answer keys (read from the scenario
   files only after the analysis is done; the analysis never sees them).

Results land in ``--out`` (default ``demo_out/<UTC time>/``, with the
symlink ``demo_out/latest`` to the newest, so a second run keeps the first):
``healthy_bag/``, ``bag/``, ``model_calibrated.yaml``, ``report/`` (Markdown +
PNG), ``model_round<N>.yaml``, ``summary.json``, ``summary.md``.
"""
import json
import os
import time

import yaml

from gear_bench.analysis_inputs import InputError, load_inputs
from gear_model.analysis.calibration import calibrate
from gear_model.analysis.compare import compare
from gear_model.analysis.diagnosis import diagnose


def add_arguments(p):
    p.add_argument('--scenario', default='other_bench_hidden_runout',
                   help='bench scenario with a hidden effect (default: other_bench_hidden_runout; see '
                        'config/scenarios/)')
    p.add_argument('--calibration-scenario', default='other_bench',
                   help='healthy run of the same bench to calibrate on (default: other_bench)')
    p.add_argument('--model', metavar='MODEL.yaml', default=None,
                   help='the model to start from (default: config/models/paper.yaml)')
    p.add_argument('--out', default=None, metavar='DIR',
                   help='output directory (default demo_out/<UTC time>/, demo_out/latest links to it)')
    p.add_argument('--speed-up', default='max', metavar='X',
                   help="/clock lockstep factor for the bench runs; 'max' = as fast as possible "
                        "(default), 'realtime' = wall-clock paced without lockstep")
    p.add_argument('--rounds', type=int, default=2, metavar='N',
                   help='diagnose/add rounds at most (default 2: find, then confirm nothing is left)')
    p.add_argument('--bag', default=None, metavar='BAG',
                   help='skip the faulty bench run and analyse this existing bag instead')
    p.add_argument('--dashboard', nargs='?', type=int, const=8080, default=None, metavar='PORT',
                   help='serve the live dashboard of the bench runs on http://127.0.0.1:PORT/ (default 8080)')
    p.add_argument('--calibration-bag', default=None, metavar='BAG',
                   help='skip the healthy bench run and calibrate on this existing bag instead')


def _say(text=''):
    print(text, flush=True)


def _record(args, scenario, bag, what):
    from gear_bench.launcher import Bench, BenchError
    speed_up = None if args.speed_up == 'realtime' else args.speed_up
    _say('== %s: bench run of scenario %s, recording %s' % (what, scenario, bag))
    started = time.monotonic()
    viewers = None if args.dashboard is None else {'dashboard': {'port': args.dashboard}}
    bench = Bench(scenario=scenario, record=bag, speed_up=speed_up, viewers=viewers)
    if viewers:
        _say('   dashboard: http://127.0.0.1:%d/' % args.dashboard)
    try:
        bench.start()
        bench.wait()
    except BenchError as exc:
        bench.stop()
        raise SystemExit('gear-bench demo: bench run failed: %s' % exc)
    bench.stop()
    for warning in bench.teardown_deadlines():
        _say('   WARNING: %s' % warning)
    failures = bench.failures()
    if failures:
        raise SystemExit('gear-bench demo: bench run failed:\n  ' + '\n  '.join(failures))
    counts = bench.recorder_counts()
    missing = sum(c['missing_blocks'] for c in counts.values())
    _say('   %.1f s of bench time in %.1f s wall; %d topics, %d messages recorded, %d missing blocks'
         % (bench.bench_time_s or 0.0, time.monotonic() - started, len(counts),
            sum(c['received'] for c in counts.values()), missing))


def _history_table(rows):
    lines = ['%-34s %16s %14s %20s' % ('step', 'DTE RMS err [m]', 'max DTE err [%]', 'accel RMS err [m/s^2]')]
    for r in rows:
        lines.append('%-34s %16.3e %14s %20s' % (r['step'], r['dte_rms_error_m'], 'n/a' if r['max_dte_error_pct']
                                                  is None else '%.1f' % r['max_dte_error_pct'],
                                                  'n/a' if r['accel_rms_error_m_s2'] is None
                                                  else '%.3e' % r['accel_rms_error_m_s2']))
    return '\n'.join(lines)


def _answer_key(scenario):
    from gear_bench.launcher import scenario_path
    with open(scenario_path(scenario), encoding='utf-8') as fh:
        tree = yaml.safe_load(fh) or {}
    plant = (tree.get('scenario') or {}).get('plant') or {}
    return {'hidden_effects': plant.get('hidden_effects') or {}, 'overrides': plant.get('overrides') or {}}


def _calibrate(args, bag, model_path):
    """Calibrate on the healthy bag; returns the calibrated model file's path."""
    _say('== 2. calibrate %s on the healthy run' % (model_path or 'config/models/paper.yaml'))
    measurement, model, chain, model_path = load_inputs(bag, model_path)
    started = time.monotonic()
    cal = calibrate(measurement, model, chain)
    _say('   fitted in %.1f s (%d model replays)' % (time.monotonic() - started, cal.n_replays))
    for e in cal.estimates:
        if e['identified']:
            _say('   %-44s %.4g +- %.2g %s (was %.4g)' % (e['key'], e['value'], e['uncertainty'], e['unit'],
                                                      e['prior']))
    for w in cal.summary:
        if 'not identifiable' in w or 'above the floor' in w or 'at the floor' in w:
            _say('   ' + w)
    path = os.path.join(args.out, 'model_calibrated.yaml')
    calibrated = cal.calibrated_model()
    calibrated.calibration['bag'] = os.path.abspath(bag)
    calibrated.to_yaml(path)
    _say('   wrote %s' % path)
    return path, cal


def run(args):
    from gear_bench.commands.compare import history_rows, write_report
    if args.out is None:
        args.out = os.path.join('demo_out', time.strftime('%Y%m%dT%H%M%SZ', time.gmtime()))
        os.makedirs(args.out)
        latest = os.path.join('demo_out', 'latest')
        if os.path.islink(latest):
            os.remove(latest)
        if not os.path.exists(latest):
            os.symlink(os.path.basename(args.out), latest)
    os.makedirs(args.out, exist_ok=True)
    healthy = args.calibration_bag or os.path.join(args.out, 'healthy_bag')
    bag = args.bag or os.path.join(args.out, 'bag')
    for path, given in ((healthy, args.calibration_bag), (bag, args.bag)):
        if given is None and os.path.exists(path):
            raise SystemExit('gear-bench demo: %s exists; remove it or choose another --out' % path)
    try:
        if args.calibration_bag is None:
            _record(args, args.calibration_scenario, healthy, '1. healthy run')
        model_path, cal = _calibrate(args, healthy, args.model)
        if args.bag is None:
            _record(args, args.scenario, bag, '3. faulty run')
        measurement, model, chain, model_path = load_inputs(bag, model_path)
    except InputError as exc:
        raise SystemExit('gear-bench demo: %s' % exc)
    for w in measurement.warnings:
        _say('   warning: ' + w)

    _say('== 4. compare with %s (effects: %s; chain: %s)' % (model_path, ', '.join(model.effect_names), chain.source))
    first = compare(measurement, model, chain)
    for words in first.summary:
        _say('   ' + words)
    history = [('calibrated model', first)]
    rounds = []
    for n in range(1, args.rounds + 1):
        _say('== 4.%d diagnose (model effects: %s)' % (n, ', '.join(model.effect_names)))
        started = time.monotonic()
        result = diagnose(measurement, model, chain)
        _say('   %d candidates fitted in %.1f s' % (len(result.candidates), time.monotonic() - started))
        for i, c in enumerate(result.candidates[:3], 1):
            _say('   #%d %-11s %-24s delta BIC %10.1f  %s' % (i, c.kind, c.name, c.delta_bic, c.evidence))
        _say('   verdict: ' + result.verdict['text'])
        rounds.append({'round': n, 'model_effects': list(model.effect_names), **result.to_json()})
        fixed = next((c.model for c in result.candidates if c.name == result.verdict.get('effect')), None)
        if fixed is None:
            break
        model = fixed
        path = os.path.join(args.out, 'model_round%d.yaml' % n)
        model.to_yaml(path)
        history.append(('+' + result.verdict['effect'], compare(measurement, model, chain)))
        _say('   wrote %s' % path)

    rows = history_rows(history)
    _say('== 5. error as effects are added')
    _say(_history_table(rows))
    doc = {'bag': os.path.abspath(bag), 'model': os.path.abspath(model_path)}
    doc.update(history[-1][1].to_json())
    doc['history'] = rows
    write_report(os.path.join(args.out, 'report'), history, measurement, doc, model)
    keys = {}
    if args.calibration_bag is None:
        keys['calibration_scenario'] = _answer_key(args.calibration_scenario)
    if args.bag is None:
        keys['scenario'] = _answer_key(args.scenario)
    for what, key in keys.items():
        _say('== answer key of the %s (scenario file, read after the analysis): bench values %s, hidden %s'
             % (what.replace('_', ' '), json.dumps(key['overrides']), json.dumps(key['hidden_effects'])))
    summary = {'scenario': args.scenario if args.bag is None else None, 'bag': os.path.abspath(bag),
               'calibration_bag': os.path.abspath(healthy), 'calibration': cal.to_json(),
               'history': rows, 'rounds': rounds, 'answer_keys': keys}
    with open(os.path.join(args.out, 'summary.json'), 'w', encoding='utf-8') as fh:
        json.dump(summary, fh, indent=2, default=float)
    with open(os.path.join(args.out, 'summary.md'), 'w', encoding='utf-8') as fh:
        fh.write('# gear_bench demo\n\ncalibrated on `%s`, diagnosed `%s`\n\n```\n%s\n```\n\n'
                 % (healthy, bag, _history_table(rows)))
        for r in rounds:
            fh.write('- round %d: %s\n' % (r['round'], r['verdict']['text']))
        for what, key in keys.items():
            fh.write('\nanswer key (%s): bench values `%s`, hidden effects `%s`\n' % (
                what, json.dumps(key['overrides']), json.dumps(key['hidden_effects'])))
    _say('wrote %s/{summary.json,summary.md,report/}' % args.out)
    return 0
