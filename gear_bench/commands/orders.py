"""`gear-bench orders BAG [--channel dte|accel] [--out DIR] [--model MODEL.yaml] [--json]`: a speed sweep's order map.

The order spectrum of the DTE (encoders) or the acceleration against the pinion speed
(:mod:`gear_model.analysis.orders`: computed order tracking over windows of whole pinion
revolutions), and the same for the model replayed on the bag's measured inputs (locked to
the encoders, :func:`gear_model.analysis.replay.replay`; the acceleration through the
model file's measurement chain). One damped mode is fitted to the mesh harmonics of each:
the measured mesh mode and the model's, and the speeds at which each mesh harmonic
crosses them. Writes into ``--out`` (default ``orders_<bag name>``):

* ``orders_<channel>.csv``: one row per window: ``time_s, pinion_speed_rpm``, then the
  amplitude of every pinion order (``order_<o>_<unit>``);
* ``campbell_<channel>.png``: frequency against speed, the measured amplitude in dB, the
  mesh-harmonic rays ``k z1 n / 60`` and the fitted modes (measured: solid; model:
  dashed), the accelerometer's mount mode for ``accel``;
* ``waterfall_<channel>.png``: the mesh-harmonic amplitudes against speed, measured and
  model, the crossing speeds marked.
"""
import csv
import json
import os
import sys

import numpy as np

from gear_bench.analysis_inputs import InputError, add_effects_dir_argument, check_output, load_inputs
from gear_model.analysis.measurement import Segment
from gear_model.analysis.orders import MIN_SPEED_RPM, crossing_speeds_rpm, fit_mode, order_map, sweep_signal
from gear_model.analysis.replay import replay
from gear_model.physics.geometry import GearGeometry
from gear_model.physics.parameters import ParameterError

#: Mesh harmonics in the map and the mode fit.
MESH_HARMONICS = tuple(range(1, 9))


def add_arguments(p):
    p.add_argument('bag', metavar='BAG', help='bag directory of a speed sweep (run-up or coast-down)')
    p.add_argument('--channel', choices=('dte', 'accel'), default='dte',
                   help='dte: the encoders\' DTE [m] (default); accel: the line-of-action acceleration [m/s^2]')
    p.add_argument('--out', metavar='DIR', default=None, help='output directory (default orders_<bag name>)')
    p.add_argument('--model', metavar='MODEL.yaml', default=None,
                   help='model whose modes are compared (default: config/models/paper.yaml)')
    p.add_argument('--revolutions', type=int, default=4, metavar='R',
                   help='pinion revolutions per window (order resolution 1/R; default 4)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    add_effects_dir_argument(p)


def _sweep_segment(measurement):
    """The span where the pinion turns faster than MIN_SPEED_RPM, as a Segment for the replay."""
    m = measurement
    speed = np.asarray(m.input_speed_rpm, dtype=float)
    fast = np.flatnonzero(speed >= MIN_SPEED_RPM)
    if fast.size < 2:
        raise InputError('bag: the pinion never turns faster than %g rpm: nothing to analyse' % MIN_SPEED_RPM)
    lo, hi = int(fast[0]), int(fast[-1])
    return Segment(float(m.time_s[lo]), float(m.time_s[hi]), float(np.percentile(speed[lo:hi], 5)),
                   float(np.mean(m.input_torque_nm[lo:hi])), float(np.mean(m.output_torque_nm[lo:hi])))


def _model_map(model, measurement, chain, geometry, channel, revolutions):
    """The model's order map over the sweep: its replay, the acceleration through the chain's path."""
    seg = _sweep_segment(measurement)
    rep = replay(model, measurement, seg, chain)
    if channel == 'dte':
        x, unit = rep.dte_m, 'm'
    else:
        source = chain.accel_source
        x = rep.deflection_accel_m_s2 if source.startswith('accel_deflection') else rep.dte_accel_m_s2
        unit = 'm/s^2'
    om = order_map(rep.time_s, rep.pinion_angle_rad, x, rep.sample_rate_hz, geometry.z1, MESH_HARMONICS[-1],
                   revolutions, counts_per_rev=None, unit=unit)      # the replay's exact angle
    if channel == 'accel':           # the path's gain and mount mode at each order's frequency
        f = om.orders[None, :] * om.pinion_speed_rpm[:, None] / 60.0
        om = type(om)(om.time_s, om.pinion_speed_rpm, om.orders,
                      om.amplitude * np.abs(chain.accel_response(f, rep.sample_rate_hz)), om.z1, om.unit)
    return om


def _write_csv(path, om):
    unit = om.unit.replace('/', '_').replace('^', '')
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['time_s', 'pinion_speed_rpm'] + ['order_%g_%s' % (o, unit) for o in om.orders])
        for t, n, row in zip(om.time_s, om.pinion_speed_rpm, om.amplitude):
            w.writerow(['%.4f' % t, '%.3f' % n] + ['%.6e' % a for a in row])


def _plots(out_dir, channel, measured, model, fits, chain, z1):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    speeds = measured.pinion_speed_rpm
    order_idx = slice(1, None)
    freq = measured.orders[order_idx][None, :] * speeds[:, None] / 60.0
    db = 20 * np.log10(np.maximum(measured.amplitude[:, order_idx], 1e-30))
    top = np.percentile(db, 99.9)
    fig, ax = plt.subplots(figsize=(9, 6))
    sc = ax.scatter(np.repeat(speeds, freq.shape[1]), freq.ravel(), c=db.ravel(), s=2, cmap='viridis',
                    vmin=top - 60, vmax=top)
    fig.colorbar(sc, ax=ax, label='amplitude [dB re 1 %s]' % measured.unit)
    n = np.array([speeds.min(), speeds.max()])
    for k in MESH_HARMONICS:
        ax.plot(n, k * z1 * n / 60.0, color='w', lw=0.6, alpha=0.7)
        ax.text(n[1], k * z1 * n[1] / 60.0, ' %dfm' % k, fontsize=7, va='center')
    for label, fit, style in (('measured', fits['measured'], '-'), ('model', fits['model'], '--')):
        ax.axhline(fit.natural_frequency_hz, color='r', ls=style, lw=1.2,
                   label='%s mesh mode %.0f Hz (zeta %.2f)' % (label, fit.natural_frequency_hz, fit.damping_ratio))
    if channel == 'accel':
        mount = float(chain.node('accelerometer')['loa_resonance_hz'])
        ax.axhline(mount, color='orange', ls=':', label='accelerometer mount mode %.0f Hz (chain)' % mount)
    ax.set_ylim(0, MESH_HARMONICS[-1] * z1 * n[1] / 60.0 * 1.05)
    ax.set_xlabel('pinion speed [rpm]')
    ax.set_ylabel('frequency [Hz]')
    ax.set_title('Campbell diagram, %s' % channel)
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'campbell_%s.png' % channel), dpi=90)
    plt.close(fig)
    fig, axes = plt.subplots(len(MESH_HARMONICS), 1, figsize=(8, 11), sharex=True)
    crossings = crossing_speeds_rpm(fits['measured'].natural_frequency_hz, z1, MESH_HARMONICS)
    for ax, k in zip(axes, MESH_HARMONICS):
        ax.semilogy(speeds, measured.mesh_harmonic(k), 'b', lw=1, label='measured')
        ax.semilogy(model.pinion_speed_rpm, model.mesh_harmonic(k), 'r--', lw=1, label='model')
        if speeds.min() <= crossings[k] <= speeds.max():
            ax.axvline(crossings[k], color='k', lw=0.6)
        ax.set_ylabel('%dfm [%s]' % (k, measured.unit), fontsize=8)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel('pinion speed [rpm]')
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'waterfall_%s.png' % channel), dpi=90)
    plt.close(fig)


def run(args):
    out_dir = args.out or 'orders_' + os.path.basename(os.path.normpath(args.bag))
    try:
        check_output(out_dir, '--out', directory=True)
        if args.revolutions < 1:
            raise InputError('--revolutions %d: at least 1 pinion revolution per window' % args.revolutions)
        measurement, model, chain, model_path = load_inputs(args.bag, args.model, None, args.effects_dir)
        g = GearGeometry.from_parameters(model.params)
        x, unit = sweep_signal(measurement, g, args.channel)
        measured = order_map(measurement.time_s, measurement.pinion_angle_rad, x, measurement.sample_rate_hz, g.z1,
                             MESH_HARMONICS[-1], args.revolutions, counts_per_rev=measurement.counts_per_rev,
                             unit=unit)
        predicted = _model_map(model, measurement, chain, g, args.channel, args.revolutions)
        fits = {'measured': fit_mode(measured, MESH_HARMONICS, args.channel),
                'model': fit_mode(predicted, MESH_HARMONICS, args.channel)}
    except (InputError, ParameterError, FloatingPointError) as exc:
        print('gear-bench orders: error: %s' % exc, file=sys.stderr)
        return 2
    os.makedirs(out_dir, exist_ok=True)
    _write_csv(os.path.join(out_dir, 'orders_%s.csv' % args.channel), measured)
    _plots(out_dir, args.channel, measured, predicted, fits, chain, g.z1)
    span = (float(measured.pinion_speed_rpm.min()), float(measured.pinion_speed_rpm.max()))
    doc = {'bag': os.path.abspath(args.bag), 'model': os.path.abspath(model_path), 'channel': args.channel,
           'unit': unit, 'windows': int(measured.time_s.size), 'speed_span_rpm': list(span),
           'out': os.path.abspath(out_dir), 'warnings': list(measurement.warnings)}
    for name, fit in fits.items():
        crossings = crossing_speeds_rpm(fit.natural_frequency_hz, g.z1, MESH_HARMONICS)
        doc[name + '_mode'] = {'natural_frequency_hz': fit.natural_frequency_hz, 'damping_ratio': fit.damping_ratio,
                               'rms_log_error': fit.rms_log_error, 'points': fit.n_points,
                               'crossing_speed_rpm': {str(k): v for k, v in crossings.items()
                                                      if span[0] <= v <= span[1]}}
    doc['mode_error_pct'] = 100.0 * (fits['model'].natural_frequency_hz / fits['measured'].natural_frequency_hz - 1)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print('%s: %d windows of %d pinion revolutions, %.0f-%.0f rpm; %s' % (
            args.bag, doc['windows'], args.revolutions, span[0], span[1], args.channel))
        for name in ('measured', 'model'):
            mode = doc[name + '_mode']
            print('  %-8s mesh mode %.0f Hz, damping ratio %.2f (fit: rms log error %.2f); crossings: %s' % (
                name, mode['natural_frequency_hz'], mode['damping_ratio'], mode['rms_log_error'],
                ', '.join('%sfm %.0f rpm' % kv for kv in mode['crossing_speed_rpm'].items()) or 'none in the sweep'))
        print('  the model\'s mesh mode is %+.1f %% off the measured one' % doc['mode_error_pct'])
        print('  wrote %s (orders_%s.csv, campbell_%s.png, waterfall_%s.png)' % (
            out_dir, args.channel, args.channel, args.channel))
        for w in doc['warnings']:
            print('warning: ' + w)
    return 0
