"""`gear-bench campaign BAGS... [--model M | --calibrate-on BAG] [--scheduler ADDRESS] [--out DIR]`.

compare + diagnose of every bag on dask.distributed (gear_bench/campaign.py,
docs/campaign.md): a LocalCluster sized to the machine, or ``--scheduler
tcp://host:8786``. Results in ``--out``: campaign.csv / campaign.parquet,
summary.md / summary.html, trend plots. A rerun skips the bags already done
with the same model; a failed bag is recorded with its reason and the rest
go on.
"""
import os
import sys
import time

from gear_bench.analysis_inputs import InputError, add_effects_dir_argument, check_output, load_effects
from gear_bench.campaign import Campaign, analyse_bag, bag_digest


def add_arguments(p):
    p.add_argument('bags', metavar='BAG', nargs='+', help='bag directories, in time order if they have no start time')
    group = p.add_mutually_exclusive_group()
    group.add_argument('--model', metavar='MODEL.yaml', default=None,
                       help='model every bag is compared with (default config/models/paper.yaml)')
    group.add_argument('--calibrate-on', metavar='BAG', default=None,
                       help='calibrate the paper model (or --base-model) on this healthy bag first, once')
    p.add_argument('--base-model', metavar='MODEL.yaml', default=None,
                   help='the model --calibrate-on starts from (default config/models/paper.yaml)')
    p.add_argument('--scheduler', metavar='ADDRESS', default=None,
                   help='an existing dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a LocalCluster)')
    p.add_argument('--workers', type=int, default=None, metavar='N',
                   help='LocalCluster workers (default: one per core, each single-threaded)')
    p.add_argument('--out', metavar='DIR', default='campaign_out', help='results directory (default campaign_out)')
    p.add_argument('--no-plots', action='store_true', help='skip the trend PNGs')
    add_effects_dir_argument(p)


def _client(args):
    from dask.distributed import Client, LocalCluster
    if args.scheduler:
        return Client(args.scheduler, timeout='30s'), None
    n = args.workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster), cluster


def _calibrated_model(args, client, out_dir):
    """The model file of the campaign: --model, or --calibrate-on's result (computed once)."""
    from gear_model.analysis.compare import default_model_path
    if not args.calibrate_on:
        return os.path.abspath(args.model or default_model_path())
    digest = bag_digest(args.calibrate_on)[:24]
    path = os.path.join(out_dir, 'model_calibrated_%s.yaml' % digest)
    if not os.path.isfile(path):
        print('campaign: calibrating on %s' % args.calibrate_on, flush=True)
        future = client.submit(_calibrate, os.path.abspath(args.calibrate_on),
                               os.path.abspath(args.base_model or default_model_path()), path,
                               tuple(os.path.abspath(d) for d in args.effects_dir), pure=False)
        message = future.result()
        if message:
            raise InputError('--calibrate-on %s: %s' % (args.calibrate_on, message))
    return path


def _calibrate(bag, model_path, out_path, effects_dirs):
    """Calibrate on a healthy bag and write the model file (a dask task); an error message or None."""
    from gear_bench.analysis_inputs import load_inputs
    from gear_model.analysis.calibration import calibrate
    from gear_model.physics.parameters import ParameterError
    try:
        measurement, model, chain, _ = load_inputs(bag, model_path, None, effects_dirs)
        calibrated = calibrate(measurement, model, chain).calibrated_model()
    except (InputError, ParameterError) as exc:
        return str(exc)
    calibrated.calibration['bag'] = bag
    tmp = out_path + '.tmp%d' % os.getpid()
    calibrated.to_yaml(tmp)
    os.replace(tmp, out_path)
    return None


def run(args):
    from dask.distributed import as_completed
    try:
        check_output(args.out, '--out', directory=True)
        os.makedirs(args.out, exist_ok=True)
        load_effects(args.effects_dir)
        bags = []
        for bag in args.bags:
            if not os.path.isdir(bag):
                raise InputError('bag %s: no such directory' % bag)
            bags.append((os.path.abspath(bag), bag_digest(bag)))
    except (InputError, OSError) as exc:
        print('gear-bench campaign: error: %s' % exc, file=sys.stderr)
        return 2
    client, cluster = _client(args)
    try:
        try:
            model_path = _calibrated_model(args, client, args.out)
        except InputError as exc:
            print('gear-bench campaign: error: %s' % exc, file=sys.stderr)
            return 2
        campaign = Campaign(args.out, model_path, args.effects_dir)
        todo = [(i, bag, digest) for i, (bag, digest) in enumerate(bags) if campaign.done(digest) is None]
        print('campaign: %d bags, %d done before, %d to do on %s (model %s)' % (
            len(bags), len(bags) - len(todo), len(todo), getattr(client.scheduler, 'address', '?'),
            model_path), flush=True)
        started = time.monotonic()
        futures = {}
        for i, bag, digest in todo:
            f = client.submit(analyse_bag, bag, model_path, campaign.effects_dirs, key='bag-%s-%s' % (
                digest[:16], campaign.model_sha256[:16]), pure=False)
            futures[f] = (i, bag, digest)
        done = 0
        for future in as_completed(futures):
            i, bag, digest = futures[future]
            try:
                result = future.result()
            except Exception as exc:     # a task that raised, or a worker lost too often: the reason is recorded
                result = {'status': 'failed', 'reason': '%s: %s' % (type(exc).__name__, exc), 'wall_s': None}
            campaign.store(bag, i, digest, result)
            done += 1
            elapsed = time.monotonic() - started
            eta = elapsed / done * (len(todo) - done)
            print('campaign: %d/%d bags (%s: %s), elapsed %.0f s, ETA %.0f s' % (
                done, len(todo), os.path.basename(bag), result['status'], elapsed, eta), flush=True)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    frame = campaign.table(bags)
    csv, parquet = campaign.write_table(frame)
    trends = campaign.write_reports(frame, figures=not args.no_plots)
    print('campaign: wrote %s, %s, %s (%d trends)' % (csv, parquet, os.path.join(campaign.out_dir, 'summary.md'),
                                                     len(trends)))
    failed = frame[frame['status'] == 'failed']['bag'].nunique() if len(frame) else 0
    return 1 if failed else 0
