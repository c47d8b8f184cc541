"""`gear-bench benchmark campaign [--bags 40]`: wall time of a campaign with 1 and with 2 workers.

Writes the synthetic endurance bags (gear_bench/synthetic/endurance.py, 2.5 s each),
calibrates once, then runs the same campaign twice on a LocalCluster, with 1
and with 2 single-threaded workers (fresh result directories), side by side
in one run: wall time, the ratio, the cluster's start-up, and the engine's
overhead per bag (the 1-worker wall time less the tasks' own time, per bag:
scheduling, moving the path in and the rows out, the client's bookkeeping).
"""
import json
import os
import shutil
import tempfile
import time


def add_arguments(p):
    p.add_argument('--bags', type=int, default=40, metavar='N', help='bags in the campaign (default 40)')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')


def _campaign(bags, model_path, out, workers):
    from dask.distributed import Client, LocalCluster, as_completed
    from gear_bench.campaign import Campaign, analyse_bag, bag_digest
    t0 = time.monotonic()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    t_up = time.monotonic() - t0
    campaign = Campaign(out, model_path)
    digests = [(b, bag_digest(b)) for b in bags]
    t1 = time.monotonic()
    futures = {client.submit(analyse_bag, b, model_path, pure=False): (i, b, d) for i, (b, d) in enumerate(digests)}
    task_s = 0.0
    for f in as_completed(futures):
        i, b, d = futures[f]
        result = f.result()
        task_s += result['wall_s'] or 0.0
        campaign.store(b, i, d, result)
    wall = time.monotonic() - t1
    client.close()
    cluster.close()
    frame = campaign.table(digests)
    return {'workers': workers, 'wall_s': round(wall, 1), 'cluster_start_s': round(t_up, 1),
            'task_s_sum': round(task_s, 1), 'done': int((frame['status'] == 'done').sum())}


def run(args):
    from gear_bench.synthetic.endurance import write_endurance
    from gear_model.analysis.calibration import calibrate
    from gear_bench.analysis_inputs import load_inputs
    from gear_model.analysis.compare import default_model_path
    from gear_model.physics.model import GearPairModel
    work = tempfile.mkdtemp(prefix='gear_bench_campaign_benchmark_')
    bags_dir = os.path.join(work, 'bags')
    t = time.monotonic()
    key = write_endurance(bags_dir, GearPairModel.from_yaml(default_model_path()), args.bags)
    write_s = time.monotonic() - t
    measurement, model, chain, _ = load_inputs(os.path.join(bags_dir, 'healthy'))
    model_path = os.path.join(work, 'model_calibrated.yaml')
    calibrate(measurement, model, chain).calibrated_model().to_yaml(model_path)
    bags = [os.path.join(bags_dir, b['bag']) for b in key['bags']]
    runs = [_campaign(bags, model_path, os.path.join(work, 'out_%d' % n), n) for n in (1, 2)]
    one, two = runs
    result = {'bags': args.bags, 'cores': os.cpu_count(), 'write_bags_s': round(write_s, 1), 'runs': runs,
              'speed_up_2_vs_1': round(one['wall_s'] / two['wall_s'], 2),
              'engine_overhead_per_bag_s': round((one['wall_s'] - one['task_s_sum']) / args.bags, 3),
              'workdir': work}
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print('campaign-benchmark: %d endurance bags (2.5 s each, written in %.0f s), %d cores, in %s' % (
            args.bags, write_s, result['cores'], work))
        for r in runs:
            print('  %d worker(s): %.1f s wall (cluster start %.1f s), tasks %.1f s in sum, %d/%d bags done' % (
                r['workers'], r['wall_s'], r['cluster_start_s'], r['task_s_sum'], r['done'], args.bags))
        print('  ratio 1 worker / 2 workers: %.2f; engine overhead %.3f s per bag' % (
            result['speed_up_2_vs_1'], result['engine_overhead_per_bag_s']))
    shutil.rmtree(bags_dir, ignore_errors=True)
    return 0
