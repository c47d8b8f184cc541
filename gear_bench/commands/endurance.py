"""`gear-bench endurance OUT [--bags N] [--seed S]`: write the synthetic endurance test's bags.

A healthy bag and N bags of a bench whose wheel tooth cracks while its POM
softens (gear_bench/synthetic/endurance.py); the truth in OUT/answer_key.json. Then:
``gear-bench campaign OUT/bag_* --calibrate-on OUT/healthy --out OUT/campaign``.
"""
import os
import sys

from gear_bench.synthetic.endurance import write_endurance


def add_arguments(p):
    p.add_argument('out', metavar='OUT', help='new directory for the bags')
    p.add_argument('--bags', type=int, default=6, metavar='N', help='bags after the healthy one (default 6)')
    p.add_argument('--seed', type=int, default=61, help='bench draw and noise seed (default 61)')


def run(args):
    from gear_model.analysis.compare import default_model_path
    from gear_model.physics.model import GearPairModel
    if os.path.exists(args.out):
        print('gear-bench endurance: error: %s exists already; give a new directory' % args.out, file=sys.stderr)
        return 2
    if args.bags < 2:
        print('gear-bench endurance: error: --bags %d: at least 2' % args.bags, file=sys.stderr)
        return 2
    key = write_endurance(args.out, GearPairModel.from_yaml(default_model_path()), args.bags, args.seed)
    print('wrote %s/healthy and %d bags (%s ... %s); truth in %s' % (
        args.out, len(key['bags']), key['bags'][0]['bag'], key['bags'][-1]['bag'],
        os.path.join(args.out, 'answer_key.json')))
    return 0
