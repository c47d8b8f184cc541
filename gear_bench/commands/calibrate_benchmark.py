"""`gear-bench benchmark calibrate`: time a calibration of a 10 s two-load bag from another bench.

Records a healthy run (5 and 10 N m at 600 rpm, 5 s each) on the bench of
``benchmark diagnose`` (drawn away from the model's nominal values) and
times ``calibrate`` of the paper model on it. Prints the wall time (target
<= 120 s on the project's 2-core machine), the number of model replays, and
the fitted values next to the drawn ones.
"""
import json
import os
import tempfile
import time

from gear_bench.commands.diagnose_benchmark import BENCH_SEED, record_bags
from gear_model.analysis.calibration import calibrate
from gear_model.bench.chain import MeasurementChain

TARGET_S = 120.0


def add_arguments(p):
    p.add_argument('--duration', type=float, default=10.0, metavar='S',
                   help='bag length [s], half at 5 N m and half at 10 N m (default %(default)s)')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')


def run(args):
    from gear_bench.bags.reader import load_measurement
    from gear_bench.synthetic.drawn_bench import draw_bench
    with tempfile.TemporaryDirectory() as tmp:
        model, healthy, _ = record_bags(tmp, args.duration, None)
        measurement = load_measurement(healthy)
        t0 = time.perf_counter()
        cal = calibrate(measurement, model, MeasurementChain.from_mapping({}))
        wall_s = time.perf_counter() - t0
    draw = draw_bench(model, BENCH_SEED, start='rolling')
    drawn = dict(draw.overrides, pom_modulus_scale=draw.notes['pom_modulus_scale'],
                 **{'accelerometer.' + k: v for k, v in draw.sensor_parameters['accelerometer'].items()},
                 **{'torque_meters.' + k: v for k, v in draw.sensor_parameters['torque_meters'].items()})
    rows = [{'key': e['key'], 'estimate': e['value'], 'uncertainty': e['uncertainty'], 'drawn': drawn.get(e['key']),
             'identified': e['identified']} for e in cal.estimates]
    figures = {'bag_duration_s': args.duration, 'conditions': len(cal.conditions),
               'calibrate_wall_s': round(wall_s, 2), 'target_s': TARGET_S, 'model_replays': cal.n_replays,
               'residual_to_floor_before': round(cal.before.ratio, 3),
               'residual_to_floor_after': round(cal.after.ratio, 3), 'healthy': cal.healthy,
               'estimates': rows, 'cpu_count': os.cpu_count(), 'load_average': round(os.getloadavg()[0], 2)}
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print('calibration of a %.0f s bag (%d conditions): %.1f s wall (target <= %.0f s), %d model replays; '
          'residual / floor %.2f -> %.2f; %d CPUs, load average %.2f' % (
              args.duration, figures['conditions'], wall_s, TARGET_S, cal.n_replays, cal.before.ratio,
              cal.after.ratio, os.cpu_count(), figures['load_average']))
    print('%-44s %12s %12s %12s  %s' % ('parameter', 'estimate', '1-sigma', 'drawn', 'identified'))
    for r in rows:
        print('%-44s %12.5g %12s %12s  %s' % (r['key'], r['estimate'],
                                             '-' if r['uncertainty'] is None else '%.3g' % r['uncertainty'],
                                             '-' if r['drawn'] is None else '%.5g' % r['drawn'], r['identified']))
    return 0
