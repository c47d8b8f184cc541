"""`gear-bench benchmark orders`: time `gear-bench orders` on a 20 s speed sweep.

Records the run-up of config/scenarios/run_up.yaml's program (100 rpm for 2 s, 100 -> 800 rpm
in 20 s at 5 N m, 1 s at 800 rpm) on the paper plant (:func:`gear_bench.bags.synthesis.synthesize_bag`,
not timed), then times ``gear-bench orders BAG --channel dte`` and ``--channel accel`` as a user
runs them (a fresh process each: imports, bag read, order map, the model replay, the mode fits and
the PNGs). Target: <= 30 s each on the project's 2-core machine.
"""
import json
import os
import subprocess
import sys
import tempfile
import time

from gear_model.analysis.compare import default_model_path
from gear_model.physics.model import GearPairModel

TARGET_S = 30.0
#: (start rpm, input torque [N m], duration [s], end rpm) of the sweep: run_up.yaml's program
RUN_UP = [(100.0, 5.0, 2.0), (100.0, 5.0, 20.0, 800.0), (800.0, 5.0, 1.0)]


def add_arguments(p):
    p.add_argument('--json', action='store_true', help='print the figures as JSON')


def run(args):
    from gear_bench.bags.synthesis import synthesize_bag
    figures = {'sweep': '100 -> 800 rpm in 20 s at 5 N m (23 s bag)', 'target_s': TARGET_S,
               'cpu_count': os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        bag = os.path.join(tmp, 'run_up')
        t0 = time.perf_counter()
        synthesize_bag(bag, GearPairModel.from_yaml(default_model_path()), RUN_UP, seed=3)
        figures['bag_synthesis_s'] = round(time.perf_counter() - t0, 1)
        figures['load_average_at_start'] = round(os.getloadavg()[0], 2)
        for channel in ('dte', 'accel'):
            t0 = time.perf_counter()
            done = subprocess.run([sys.executable, '-m', 'gear_bench.cli', 'orders', bag, '--channel', channel,
                                   '--out', os.path.join(tmp, 'out_' + channel), '--json'],
                                  capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if done.returncode != 0:
                print('benchmark orders: gear-bench orders --channel %s failed:\n%s' % (channel, done.stderr))
                return 1
            doc = json.loads(done.stdout)
            figures[channel] = {'wall_s': round(wall, 1), 'windows': doc['windows'],
                                'mode_error_pct': round(doc['mode_error_pct'], 2)}
    figures['load_average_at_end'] = round(os.getloadavg()[0], 2)
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print('gear-bench orders on a %s, %d CPUs (bag synthesis %.1f s, not timed; load average %.2f -> %.2f)' % (
        figures['sweep'], os.cpu_count(), figures['bag_synthesis_s'], figures['load_average_at_start'],
        figures['load_average_at_end']))
    for channel in ('dte', 'accel'):
        f = figures[channel]
        print('  --channel %-5s %5.1f s wall (target <= %.0f s), measured vs model mesh mode %s %%' % (
            channel, f['wall_s'], TARGET_S, f['mode_error_pct']))
    return 0
