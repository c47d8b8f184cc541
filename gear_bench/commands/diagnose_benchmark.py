"""`gear-bench benchmark diagnose`: time a diagnosis of a 10 s two-load bag from another bench.

Draws a bench away from the model's nominal values
(:func:`gear_bench.synthetic.drawn_bench.draw_bench`), records a healthy run and a
run with a hidden pinion runout on it (5 and 10 N m at 600 rpm, 5 s each),
calibrates the paper model on the healthy run (not timed) and times
``diagnose`` of the faulty run with every catalogue candidate and the
recalibration. Prints the wall time (target <= 60 s on the project's
2-core machine), the number of model replays, replays per second of wall time and the
wall time per replay.
"""
import json
import os
import tempfile
import time

from gear_model.analysis.calibration import calibrate
from gear_model.bench.chain import MeasurementChain
from gear_model.analysis.compare import default_model_path
from gear_model.analysis.diagnosis import diagnose
from gear_model.physics.model import GearPairModel

TARGET_S = 60.0
#: The benchmark's bench (a fixed draw, so that runs are comparable).
BENCH_SEED = 2026


def add_arguments(p):
    p.add_argument('--duration', type=float, default=10.0, metavar='S',
                   help='bag length [s], half at 5 N m and half at 10 N m (default %(default)s)')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')


def record_bags(directory, duration_s, effects):
    """(healthy bag, faulty bag, draw) of the benchmark's bench."""
    from gear_bench.synthetic.drawn_bench import draw_bench, record
    model = GearPairModel.from_yaml(default_model_path())
    draw = draw_bench(model, BENCH_SEED, start='rolling')
    ops = [(600.0, 5.0, duration_s / 2), (600.0, 10.0, duration_s / 2)]
    healthy = os.path.join(directory, 'healthy')
    record(healthy, model, draw, ops, seed=1)
    faulty = None
    if effects:
        faulty = os.path.join(directory, 'faulty')
        record(faulty, model, draw, ops, effects=effects, seed=2)
    return model, healthy, faulty


def run(args):
    from gear_bench.bags.reader import load_measurement
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        model, healthy, faulty = record_bags(tmp, args.duration,
                                             {'pinion_runout': {'eccentricity_m': 1.2e-5, 'phase_rad': 1.0}})
        synth_s = time.perf_counter() - t0
        cal = calibrate(load_measurement(healthy), model, MeasurementChain.from_mapping({}))
        calibrated = cal.calibrated_model()
        chain = MeasurementChain.from_mapping(calibrated.sensors)
        t0 = time.perf_counter()
        measurement = load_measurement(faulty)
        load_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = diagnose(measurement, calibrated, chain)
        diagnose_s = time.perf_counter() - t0
    figures = {
        'bag_duration_s': args.duration, 'conditions': len(result.conditions),
        'candidates': [c.name for c in result.candidates],
        'diagnose_wall_s': round(diagnose_s, 2), 'target_s': TARGET_S,
        'model_replays': result.n_simulations,
        'time_per_replay_ms': round(1e3 * diagnose_s / max(result.n_simulations, 1), 1),
        'replays_per_s': round(result.n_simulations / diagnose_s, 1),
        'bag_load_s': round(load_s, 2), 'bag_synthesis_s': round(synth_s, 2),
        'verdict': result.verdict['text'], 'cpu_count': os.cpu_count(),
        'load_average': round(os.getloadavg()[0], 2),
    }
    if args.json:
        print(json.dumps(figures, indent=2))
    else:
        print('diagnosis of a %.0f s bag (%d conditions) with %d candidates (%s): %.1f s wall (target <= %.0f s), '
              '%d model replays, %.1f replays/s (%.1f ms each); bag load %.1f s; %d CPUs, load average %.2f' % (
                  args.duration, figures['conditions'], len(figures['candidates']), ', '.join(figures['candidates']),
                  diagnose_s, TARGET_S, result.n_simulations, figures['replays_per_s'], figures['time_per_replay_ms'],
                  load_s,
                  os.cpu_count(), figures['load_average']))
        print('verdict: ' + result.verdict['text'])
    return 0
