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
    'benchmark': ('benchmark', 'integrator real-time factor vs solve_ivp'),
    'up': ('up', 'start the whole bench suite as separate processes'),
    'demo': ('demo', 'bench demo: hidden-effect scenario, record, analyze, diagnose'),
    'bench-benchmark': ('bench_benchmark', 'suite CPU and speed-up benchmark'),
    'bag-recover': ('bag_recover', 'recover a bag whose recorder was killed'),
    'calibrate': ('calibrate', 'fit the bench values and the sensor chain to a healthy run'),
    'compare': ('compare', 'compare a bag with the model'),
    'diagnose': ('diagnose', 'find the physical effect the model is missing'),
    'diagnose-benchmark': ('diagnose_benchmark', 'time a diagnosis of a 10 s bag'),
    'calibrate-benchmark': ('calibrate_benchmark', 'time a calibration of a 10 s two-load bag'),
    'campaign': ('campaign', 'compare + diagnose many bags on dask.distributed; one table, trends'),
    'campaign-benchmark': ('campaign_benchmark', 'wall time of a 40-bag campaign with 1 and 2 workers'),
    'endurance': ('endurance', 'write the bags of a synthetic endurance test (a crack grows, the POM softens)'),
    'dashboard': ('dashboard', 'live web dashboard of the bench (or of a bag replayed)'),
    'effects': ('effects', 'list every effect (catalogue and user) with parameters and signatures'),
    'new-effect': ('new_effect', 'write a template effect file and its test stub'),
}


def main(argv=None):
    parser = argparse.ArgumentParser(prog='gear-bench', description=__doc__)
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    modules = {}
    for name, (module, help_text) in COMMANDS.items():
        try:
            mod = importlib.import_module('gear_bench.commands.' + module)
        except ModuleNotFoundError as exc:
            if exc.name != 'gear_bench.commands.' + module:
                raise
            continue
        p = sub.add_parser(name, help=help_text)
        mod.add_arguments(p)
        modules[name] = mod
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return modules[args.command].run(args) or 0


if __name__ == '__main__':
    sys.exit(main())
