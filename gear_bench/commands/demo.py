"""`gear-bench demo`: the bench demo, end to end.

1. Bring up the whole bench (real nodes in separate processes) with a scenario
   whose "physical" gear pair has an effect the paper model lacks, and record
   a bag with the project's recorder (measured topics only).
2. Compare the bag with the paper's model (``config/models/paper.yaml``).
3. Diagnose: fit every catalogue effect and calibration parameter, rank them,
   add the verdict's fix; repeat until the verdict is "no missing effect"
   (at most ``--rounds``).
4. Print and write the history of the error as effects are added, the reports
   with plots, and finally the scenario's answer key (read from the scenario
   file only after the diagnosis is done; the diagnosis never sees it).

Results land in ``--out`` (default ``demo_out/<UTC time>/``, with the
symlink ``demo_out/latest`` to the newest, so a second run keeps the first):
``bag/``, ``report/`` (Markdown + PNG), ``model_round<N>.yaml``,
``summary.json``, ``summary.md``.
"""
import json
import os
import time

import yaml

from gear_model.compare import compare, default_model_path
from gear_model.diagnosis import diagnose
from gear_model.model import GearPairModel
from gear_model.parameters import ParameterError


def add_arguments(p):
    p.add_argument('--scenario', default='hidden_runout',
                   help='bench scenario with a hidden effect (default: hidden_runout; see config/scenarios/)')
    p.add_argument('--model', metavar='MODEL.yaml', default=None,
                   help='the model to start from (default: config/models/paper.yaml)')
    p.add_argument('--out', default=None, metavar='DIR',
                   help='output directory (default demo_out/<UTC time>/, demo_out/latest links to it)')
    p.add_argument('--speed-up', default='max', metavar='X',
                   help="/clock lockstep factor for the bench run; 'max' = as fast as possible "
                        "(default), 'realtime' = wall-clock paced without lockstep")
    p.add_argument('--rounds', type=int, default=2, metavar='N',
                   help='diagnose/add rounds at most (default 2: find, then confirm nothing is left)')
    p.add_argument('--bag', default=None, metavar='BAG',
                   help='skip the bench run and analyse this existing bag instead')


def _say(text=''):
    print(text, flush=True)


def _record(args, bag):
    from gear_bench.launcher import Bench, BenchError
    speed_up = None if args.speed_up == 'realtime' else args.speed_up
    _say('== 1. bench run: scenario %s, recording %s' % (args.scenario, bag))
    started = time.monotonic()
    bench = Bench(scenario=args.scenario, record=bag, speed_up=speed_up)
    try:
        bench.start()
        bench.wait()
    except BenchError as exc:
        bench.stop()
        raise SystemExit('gear-bench demo: bench run failed: %s' % exc)
    bench.stop()
    failures = bench.failures()
    if failures:
        raise SystemExit('gear-bench demo: bench run failed:\n  ' + '\n  '.join(failures))
    counts = bench.recorder_counts()
    missing = sum(c['missing_blocks'] for c in counts.values())
    _say('   %.1f s of bench time in %.1f s wall; %d topics, %d messages recorded, %d missing blocks'
         % (bench.bench_time_s or 0.0, time.monotonic() - started, len(counts),
            sum(c['received'] for c in counts.values()), missing))


def _history_row(label, result):
    accel = [c.metrics['accel_rms_error_m_s2'] for c in result.conditions]
    return {'step': label, 'effects': list(result.effects),
            'dte_rms_error_m': result.dte_rms_error_m,
            'max_dte_error_pct': result.max_dte_error_pct,
            'accel_rms_error_m_s2': (sum(a * a for a in accel) / len(accel)) ** 0.5}


def _history_table(rows):
    lines = ['%-34s %16s %14s %20s' % ('step', 'DTE RMS err [m]', 'max DTE err [%]', 'accel RMS err [m/s^2]')]
    for r in rows:
        lines.append('%-34s %16.3e %14.1f %20.3e' % (r['step'], r['dte_rms_error_m'],
                                                       r['max_dte_error_pct'], r['accel_rms_error_m_s2']))
    return '\n'.join(lines)


def _answer_key(scenario):
    from gear_bench.launcher import scenario_path
    with open(scenario_path(scenario), encoding='utf-8') as fh:
        tree = yaml.safe_load(fh) or {}
    plant = (tree.get('scenario') or {}).get('plant') or {}
    return {'hidden_effects': plant.get('hidden_effects') or {}, 'overrides': plant.get('overrides') or {}}


def run(args):
    from gear_bench.bag_reader import BagError, load_measurement
    from gear_bench.commands.compare import write_report
    if args.out is None:
        args.out = os.path.join('demo_out', time.strftime('%Y%m%dT%H%M%SZ', time.gmtime()))
        os.makedirs(args.out)
        latest = os.path.join('demo_out', 'latest')
        if os.path.islink(latest):
            os.remove(latest)
        if not os.path.exists(latest):
            os.symlink(os.path.basename(args.out), latest)
    os.makedirs(args.out, exist_ok=True)
    bag = args.bag or os.path.join(args.out, 'bag')
    if args.bag is None:
        if os.path.exists(bag):
            raise SystemExit('gear-bench demo: %s exists; remove it or choose another --out' % bag)
        _record(args, bag)
    try:
        model_path = args.model or default_model_path()
        model = GearPairModel.from_yaml(model_path)
        measurement = load_measurement(bag)
    except (BagError, ParameterError, FileNotFoundError) as exc:
        raise SystemExit('gear-bench demo: %s' % exc)
    for w in measurement.warnings:
        _say('   warning: ' + w)

    _say('== 2. compare with %s (effects: %s)' % (model_path, ', '.join(model.effect_names)))
    first = compare(measurement, model)
    for words in first.words:
        _say('   ' + words)
    history = [('model', first)]
    rounds = []
    for n in range(1, args.rounds + 1):
        _say('== 3.%d diagnose (model effects: %s)' % (n, ', '.join(model.effect_names)))
        started = time.monotonic()
        result = diagnose(measurement, model)
        _say('   %d candidates fitted in %.1f s' % (len(result.candidates), time.monotonic() - started))
        for i, c in enumerate(result.candidates[:3], 1):
            _say('   #%d %-11s %-24s explains %4.0f %%  %s' % (
                i, c.kind, c.name, 100 * c.explained_fraction, c.evidence))
        _say('   verdict: ' + result.verdict['text'])
        rounds.append({'round': n, 'model_effects': list(model.effect_names), **result.to_json()})
        fixed = next((c.model for c in result.candidates if c.name == result.verdict.get('effect')), None)
        if fixed is None:
            break
        model = fixed
        path = os.path.join(args.out, 'model_round%d.yaml' % n)
        model.to_yaml(path)
        history.append(('+' + result.verdict['effect'], compare(measurement, model)))
        _say('   wrote %s' % path)

    rows = [_history_row(label, r) for label, r in history]
    _say('== 4. error as effects are added')
    _say(_history_table(rows))
    doc = {'bag': os.path.abspath(bag), 'model': os.path.abspath(model_path)}
    doc.update(history[-1][1].to_json())
    doc['history'] = rows
    write_report(os.path.join(args.out, 'report'), history, measurement, doc, model)
    key = _answer_key(args.scenario) if args.bag is None else None
    if key is not None:
        _say('== answer key (scenario file, read after the diagnosis): hidden %s, overrides %s'
             % (json.dumps(key['hidden_effects']), json.dumps(key['overrides'])))
    summary = {'scenario': args.scenario if args.bag is None else None, 'bag': os.path.abspath(bag),
               'history': rows, 'rounds': rounds, 'answer_key': key}
    with open(os.path.join(args.out, 'summary.json'), 'w', encoding='utf-8') as fh:
        json.dump(summary, fh, indent=2)
    with open(os.path.join(args.out, 'summary.md'), 'w', encoding='utf-8') as fh:
        fh.write('# gear_bench demo\n\nbag `%s`\n\n```\n%s\n```\n\n' % (bag, _history_table(rows)))
        for r in rounds:
            fh.write('- round %d: %s\n' % (r['round'], r['verdict']['text']))
        if key is not None:
            fh.write('\nanswer key: hidden effects `%s`\n' % json.dumps(key['hidden_effects']))
    _say('wrote %s/{summary.json,summary.md,report/}' % args.out)
    return 0

