"""`gear-bench` command line: one sub-command per module in gear_bench/commands/."""
import os

# One BLAS thread per process, set before numpy loads: the analysis runs its own processes (a
# diagnosis' hypotheses, a campaign's bags), and BLAS threads beside them only spin on two cores
# (measured: a diagnosis of bench D's two-load bag 60 s with them, 40 s without). A user's setting wins.
for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_name, '1')

import argparse  # noqa: E402 (after the thread settings)
import importlib  # noqa: E402
import sys  # noqa: E402

# sub-command -> module in gear_bench.commands providing add_arguments(p) and run(args)
COMMANDS = {
    'paper-check': ('paper_check', 'print the paper-vs-model table (Table 5, contact ratio, spectra)'),
    'up': ('up', 'start the whole bench suite as separate processes'),
    'demo': ('demo', 'bench demo: hidden-effect scenario, record, analyze, diagnose'),
    'bag-recover': ('bag_recover', 'recover a bag whose recorder was killed'),
    'calibrate': ('calibrate', 'fit the bench values and the sensor chain to a healthy run'),
    'compare': ('compare', 'compare a bag with the model'),
    'orders': ('orders', 'order map of a speed sweep against speed (Campbell, waterfall, CSV) and its mesh mode'),
    'indicators': ('indicators', 'gear condition indicators (FM0, FM4, NA4, M6A, M8A, sidebands) of a bag'),
    'diagnose': ('diagnose', 'find the physical effect the model is missing'),
    'campaign': ('campaign', 'compare + diagnose many bags on dask.distributed; one table, trends'),
    'endurance': ('endurance', 'write the bags of a synthetic endurance test (a crack grows, the POM softens)'),
    'dashboard': ('dashboard', 'live web dashboard of the bench (or of a bag replayed)'),
    'effects': ('effects', 'list every effect (catalogue and user) with parameters and signatures'),
    'new-effect': ('new_effect', 'write a template effect file and its test stub'),
}
# `gear-bench benchmark <sub>`: sub -> (module, help); `gear-bench benchmark` alone runs `plant`
BENCHMARKS = {
    'plant': ('benchmark', 'integrator real-time factor vs solve_ivp'),
    'bench': ('bench_benchmark', 'suite CPU per node at 50 kHz real time, overruns, lockstep speed-up'),
    'calibrate': ('calibrate_benchmark', 'time a calibration of a 10 s two-load bag'),
    'diagnose': ('diagnose_benchmark', 'time a diagnosis of a 10 s two-load bag'),
    'campaign': ('campaign_benchmark', 'wall time of a 40-bag campaign with 1 and 2 workers'),
    'orders': ('orders_benchmark', 'time gear-bench orders on a 20 s run-up'),
}
#: The names the benchmarks had before `gear-bench benchmark <sub>` (kept for one release, deprecated).
DEPRECATED = {'bench-benchmark': 'bench', 'calibrate-benchmark': 'calibrate', 'diagnose-benchmark': 'diagnose',
              'campaign-benchmark': 'campaign'}


def main(argv=None):
    parser = argparse.ArgumentParser(prog='gear-bench', description=__doc__)
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    modules = {}
    for name, (module, help_text) in COMMANDS.items():
        mod = _module(module)
        if mod is not None:
            mod.add_arguments(sub.add_parser(name, help=help_text))
            modules[name] = mod
    bench = sub.add_parser('benchmark', help='the benchmarks: plant (default), bench, calibrate, diagnose, campaign, orders')
    _module(BENCHMARKS['plant'][0]).add_arguments(bench)
    bench_sub = bench.add_subparsers(dest='benchmark', metavar='BENCHMARK')
    for name, (module, help_text) in BENCHMARKS.items():
        mod = _module(module)
        if mod is not None:
            mod.add_arguments(bench_sub.add_parser(name, help=help_text))
            modules['benchmark', name] = mod
    for old, new in DEPRECATED.items():
        mod = modules.get(('benchmark', new))
        if mod is not None:
            mod.add_arguments(sub.add_parser(old, help='deprecated: gear-bench benchmark %s' % new))
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if args.command in DEPRECATED:
        print('gear-bench %s is deprecated (kept for one release): use gear-bench benchmark %s'
              % (args.command, DEPRECATED[args.command]), file=sys.stderr)
        return modules['benchmark', DEPRECATED[args.command]].run(args) or 0
    if args.command == 'benchmark':
        return modules['benchmark', args.benchmark or 'plant'].run(args) or 0
    return modules[args.command].run(args) or 0


def _module(name):
    """gear_bench.commands.<name>, or None when its optional dependencies are missing."""
    try:
        return importlib.import_module('gear_bench.commands.' + name)
    except ModuleNotFoundError as exc:
        if exc.name != 'gear_bench.commands.' + name:
            raise
        return None


if __name__ == '__main__':
    sys.exit(main())
