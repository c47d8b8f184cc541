"""`gear-bench compare BAG [--model MODEL.yaml] [--add EFFECT[=k=v,...]]... [--json] [--report DIR]`.

Replays the bag's measured inputs through the model, aligns model and
measurement in shaft angle (per-shaft TSA) and reports per operating
condition: DTE RMS error, max-DTE error in % (Table 5 style), acceleration
RMS error, error at each mesh harmonic and shaft-order sideband, the residual
split by order / tooth / sector and in words (gear_model/analysis/compare.py,
docs/analysis.md). Each ``--add`` is a step of the history: bare model ->
+effect1 -> +effect2, with the error after each step. ``--report DIR`` writes
``report.md`` with PNG plots (matplotlib, Agg).
"""
import json
import os
import sys

import numpy as np
import yaml

from gear_bench.analysis_inputs import InputError, add_effects_dir_argument, add_window_argument, check_output, load_inputs, load_model
from gear_model.analysis.compare import compare_history
from gear_model.physics.geometry import GearGeometry
from gear_model.physics.parameters import ParameterError
from gear_model.analysis.signature import DTE_MESH_HARMONICS


def add_arguments(p):
    p.add_argument('bag', metavar='BAG', help='bag directory (sqlite3 or mcap) of the bench topics')
    p.add_argument('--model', metavar='MODEL.yaml', default=None,
                   help='model file (default: config/models/paper.yaml)')
    p.add_argument('--add', metavar='EFFECT[=k=v,...]', action='append', default=[],
                   help='add an effect (one history step each); list values separated by ";", '
                        'e.g. --add pinion_runout=eccentricity_m=2e-5,phase_rad=0.3')
    p.add_argument('--json', action='store_true', help='print the result as JSON (keys: docs/analysis.md)')
    p.add_argument('--report', metavar='DIR', default=None, help='write report.md and PNG plots into DIR')
    add_window_argument(p)
    add_effects_dir_argument(p)


def _value(text):
    """An --add value: int, float (``2e-5`` too), else a YAML scalar (true, names)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return yaml.safe_load(text)


def parse_add(spec):
    """``'name=k=v,k2=v2'`` -> ``(name, {k: v, k2: v2})``; ';' separates the items of a list value."""
    name, _, rest = spec.partition('=')
    params = {}
    for item in filter(None, rest.split(',')):
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise ParameterError('--add ' + spec, item, 'parameters as key=value separated by commas')
        parts = [_value(v) for v in value.split(';')]
        params[key] = tuple(parts) if len(parts) > 1 else parts[0]
    if not name:
        raise ParameterError('--add', spec, 'EFFECT or EFFECT=key=value,...')
    return name, params


def history_rows(history):
    """JSON rows of a compare history: the errors after each step."""
    return [{'step': label, 'effects': list(r.effects), 'dte_rms_error_m': r.dte_rms_error_m,
             'max_dte_error_pct': r.max_dte_error_pct, 'accel_rms_error_m_s2': r.accel_rms_error_m_s2}
            for label, r in history]


def _pct(value, width):
    return '%*s' % (width, 'n/a') if value is None else '%+*.1f' % (width, value)


def _table(doc):
    lines = ['bag %s, model %s (effects: %s)' % (doc['bag'], doc['model'], ', '.join(doc['effects']))]
    head = ('condition', 'DTE RMS err [m]', 'meas [m]', 'floor [m]', 'max DTE meas [m]', 'model [m]',
            'err [%]', 'accel RMS err [m/s^2]')
    lines.append('%-20s %15s %10s %10s %16s %10s %8s %21s' % head)
    for c in doc['conditions']:
        maxes = ['%16s' % 'n/a', '%10s' % 'n/a'] if c['max_dte_measured_m'] is None else [
            '%16.4e' % c['max_dte_measured_m'], '%10.4e' % c['max_dte_model_m']]
        lines.append('%-20s %15.3e %10.3e %10.2e %s %s %s %s' % (
            '%.0f rpm %.2f N m' % (c['pinion_speed_rpm'], c['input_torque_nm']), c['dte_rms_error_m'],
            c['dte_rms_measured_m'], c['floor_dte_residual_rms_m'], maxes[0], maxes[1],
            _pct(c['max_dte_error_pct'], 8), '%21s' % _cell(c['accel_rms_error_m_s2'], '%.3e')))
    for c in doc['conditions']:
        top = sorted(c['orders'], key=lambda o: -o['residual_energy_fraction'])[:5]
        lines.append('  %.0f rpm %.2f N m largest residual orders: %s' % (
            c['pinion_speed_rpm'], c['input_torque_nm'],
            ', '.join('%s %.2e m (%.0f %%)' % (o['label'], o['residual_m'], 100 * o['residual_energy_fraction'])
                      for o in top)))
    for c in doc['conditions']:
        lines.append('  %.0f rpm %.2f N m condition indicators (FM0 / FM4 / NA4 / sideband index): %s' % (
            c['pinion_speed_rpm'], c['input_torque_nm'], ', '.join(
                '%s %.3g / %.3g / %.3g / %.3g %s' % (tsa, v['fm0'], v['fm4'], v['na4'], v['sideband_index'],
                                                   'm' if tsa.startswith('dte') else 'm/s^2')
                for tsa, v in c['condition_indicators'].items())))
    lines += ['  ' + w for w in doc['summary']]
    if len(doc['history']) > 1:
        lines.append('history:')
        lines.append('  %-28s %18s %18s' % ('step', 'DTE RMS error [m]', 'max-DTE error [%]'))
        for h in doc['history']:
            lines.append('  %-28s %18.3e %18s' % (h['step'], h['dte_rms_error_m'], _pct(h['max_dte_error_pct'], 18)))
    lines += ['warning: ' + w for w in doc['warnings']]
    return '\n'.join(lines)


def _cell(value, fmt):
    return 'n/a' if value is None else fmt % value


def write_report(directory, history, measurement, doc, model):
    """Write ``report.md`` and its PNGs into ``directory``.

    Plots per condition: DTE overlay (TSA per shaft), DTE and acceleration
    order spectra on a mesh-order axis, residual spectrum with its orders
    labelled, residual vs pinion and wheel angle; and the error history.
    """
    import matplotlib
    matplotlib.use('Agg')

    os.makedirs(directory, exist_ok=True)
    g = GearGeometry.from_parameters(model.params)
    md = _report_head(doc)
    for i, (c0, c) in enumerate(zip(history[0][1].conditions, history[-1][1].conditions)):
        _report_condition(md, directory, 'c%d' % i, c0, c, history, g)
    _report_history(md, directory, doc)
    if doc['warnings']:
        md += ['', '## Warnings', ''] + ['- ' + w for w in doc['warnings']]
    with open(os.path.join(directory, 'report.md'), 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(md) + '\n')


def _report_head(doc):
    """The report's first lines: bag, model, chain and one table row per condition, then the words."""
    md = ['# gear-bench compare', '', 'Bag `%s`, model `%s`, effects: %s; measurement chain: %s.' % (
        doc['bag'], doc['model'], ', '.join(doc['effects']), doc['chain']), '',
        'DTE figures are angle-domain (per-shaft TSA, %d mesh harmonics, mean removed), the model replayed '
        'locked to the encoders and seen through the chain, its mesh phase fitted (docs/analysis.md).'
        % DTE_MESH_HARMONICS, '',
        '| condition | DTE RMS error [m] | measured [m] | floor [m] | max DTE measured [m] | model [m] | '
        'error [%] | accel RMS error [m/s^2] |', '|---|---|---|---|---|---|---|---|']
    for c in doc['conditions']:
        md.append('| %.0f rpm, %.2f N m | %.3e | %.3e | %.2e | %s | %s | %s | %s |' % (
            c['pinion_speed_rpm'], c['input_torque_nm'], c['dte_rms_error_m'], c['dte_rms_measured_m'],
            c['floor_dte_residual_rms_m'], _cell(c['max_dte_measured_m'], '%.4e'), _cell(c['max_dte_model_m'], '%.4e'),
            _cell(c['max_dte_error_pct'], '%+.1f'), _cell(c['accel_rms_error_m_s2'], '%.3e')))
    return md + ['', '## In words', ''] + ['- ' + w for w in doc['summary']]


def _report_condition(md, directory, tag, c0, c, history, g):
    """One condition's section: its words, its strongest residual orders and its four plots."""
    import matplotlib.pyplot as plt
    md += ['', '## %s' % c.segment.label, '', c.summary, '',
           '| order | kind | measured [m] | model [m] | residual [m] | share of residual energy |',
           '|---|---|---|---|---|---|']
    for o in sorted(c.orders, key=lambda o: -o['residual_energy_fraction'])[:8]:
        md.append('| %s | %s | %.3e | %.3e | %.3e | %.1f %% |' % (
            o['label'], o['kind'], o['measured_m'], o['model_m'], o['residual_m'],
            100 * o['residual_energy_fraction']))
    angle = {shaft: np.degrees(np.arange(c.measured_tsa['dte', shaft].size) * 2 * np.pi
                               / c.measured_tsa['dte', shaft].size) for shaft in ('pinion', 'wheel')}
    fig, ax = plt.subplots(2, 1, figsize=(9, 6))
    for a, shaft in zip(ax, ('pinion', 'wheel')):
        a.plot(angle[shaft], c.measured_tsa['dte', shaft], 'k', label='measured')
        if c0 is not c:
            a.plot(angle[shaft], c0.model_tsa['dte', shaft], 'C1', lw=0.8, label=history[0][0])
        a.plot(angle[shaft], c.model_tsa['dte', shaft], 'C0', lw=0.8, label=history[-1][0])
        a.set_xlabel('%s angle [deg]' % shaft)
        a.set_ylabel('DTE %s TSA [m]' % shaft)
        a.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    _save(fig, directory, '%s_dte_overlay.png' % tag, md, 'DTE overlay (TSA per shaft, mean removed)')

    fig, ax = plt.subplots(2, 1, figsize=(9, 6))
    for a, signal, unit in ((ax[0], 'dte', 'm'), (ax[1], 'accel', 'm/s^2')):
        rows = c.orders if signal == 'dte' else c.accel_orders
        suffix = 'm' if signal == 'dte' else 'm_s2'
        for key, style, label in (('measured_' + suffix, 'ko', 'measured'), ('model_' + suffix, 'C0.', 'model')):
            x = [o['order'] / (g.z1 if o['shaft'] == 'pinion' else g.z2) for o in rows]
            a.semilogy(x, [o[key] + 1e-15 for o in rows], style, ms=3, label=label)
        a.set_xlabel('mesh order [-] (mesh harmonics, shaft orders and sidebands)')
        a.set_ylabel('%s amplitude [%s]' % ('DTE' if signal == 'dte' else 'accel LOA', unit))
        a.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, directory, '%s_spectra.png' % tag, md, 'Order spectra on a mesh-order axis')

    fig, ax = plt.subplots(figsize=(9, 3.5))
    bottom = 1e-3 * max(o['residual_m'] for o in c.orders) + 1e-15
    for o in c.orders:
        x = o['order'] / (g.z1 if o['shaft'] == 'pinion' else g.z2)
        ax.vlines(x, bottom, max(o['residual_m'], bottom), color='C0' if o['shaft'] == 'pinion' else 'C3')
    for o in sorted(c.orders, key=lambda o: -o['residual_m'])[:6]:
        x = o['order'] / (g.z1 if o['shaft'] == 'pinion' else g.z2)
        ax.annotate(o['label'], (x, o['residual_m']), fontsize=8, rotation=30)
    ax.axhline(c.metrics['floor_dte_residual_rms_m'], color='0.5', ls='--', lw=0.8,
               label='residual floor (RMS over all orders)')
    ax.set_yscale('log')
    ax.legend(fontsize=8)
    ax.set_xlabel('mesh order [-] (blue: pinion orders, red: wheel orders)')
    ax.set_ylabel('residual amplitude [m]')
    fig.tight_layout()
    _save(fig, directory, '%s_residual_spectrum.png' % tag, md, 'Residual spectrum, orders labelled')

    fig, ax = plt.subplots(2, 1, figsize=(9, 6))
    for a, shaft, z in ((ax[0], 'pinion', g.z1), (ax[1], 'wheel', g.z2)):
        a.plot(angle[shaft], c.measured_tsa['dte', shaft] - c.model_tsa['dte', shaft], 'C3')
        for j in range(z):
            a.axvline(360.0 * j / z, color='0.85', lw=0.5)
        a.set_xlabel('%s angle [deg] (grey: tooth j enters contact)' % shaft)
        a.set_ylabel('residual [m]')
    fig.tight_layout()
    _save(fig, directory, '%s_residual_angle.png' % tag, md, 'Residual vs pinion and wheel angle')


def _report_history(md, directory, doc):
    """The history table (error vs effects added) and its plot."""
    import matplotlib.pyplot as plt
    md += ['', '## History: error vs effects added', '',
           '| step | effects | DTE RMS error [m] | max-DTE error [%] | accel RMS error [m/s^2] |',
           '|---|---|---|---|---|']
    for h in doc['history']:
        md.append('| %s | %s | %.3e | %s | %s |' % (h['step'], ', '.join(h['effects']), h['dte_rms_error_m'],
                                                   _cell(h['max_dte_error_pct'], '%.1f'),
                                                   _cell(h['accel_rms_error_m_s2'], '%.3e')))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.semilogy([h['step'] for h in doc['history']], [h['dte_rms_error_m'] for h in doc['history']], 'o-')
    floor = max(c['floor_dte_residual_rms_m'] for c in doc['conditions'])
    ax.axhline(floor, color='0.5', ls='--', label='measurement floor')
    ax.set_ylabel('DTE RMS error [m]')
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, directory, 'history.png', md, 'Error history')


def _save(fig, directory, name, md, title):
    import matplotlib.pyplot as plt
    fig.savefig(os.path.join(directory, name), dpi=90)
    plt.close(fig)
    md += ['', '![%s](%s)' % (title, name)]


def run(args):
    try:
        if args.report:
            check_output(args.report, '--report', directory=True)
        model, _ = load_model(args.model, args.effects_dir)
        steps = [parse_add(s) for s in args.add]
        for name, params in steps:       # validate every step before reading the bag
            model.with_effect(name, **params)
        measurement, model, chain, model_path = load_inputs(args.bag, args.model, args.window, args.effects_dir)
        history = compare_history(measurement, model, chain, steps)
    except (InputError, ParameterError, FloatingPointError) as exc:
        print('gear-bench compare: error: %s' % exc, file=sys.stderr)
        return 2
    final = history[-1][1]
    doc = {'bag': os.path.abspath(args.bag), 'model': os.path.abspath(model_path)}
    doc.update(final.to_json())
    doc['history'] = history_rows(history)
    if args.report:
        write_report(args.report, history, measurement, doc, model)
    print(json.dumps(doc, indent=2) if args.json else _table(doc))
    return 0
