"""`gear-bench benchmark plant [--json] [--against REF]`: RK4 kernel real-time factor vs solve_ivp, same case, same run.

Case: config/models/paper.yaml (every paper effect on) at 600 rpm, 10 N m, 50 kHz
output. Measured:

* real-time factor of :func:`gear_model.physics.dynamics.simulate` (simulated s / wall s,
  median and best of repeats, and simulated s / process CPU s; the kernel runs on
  one core), also with every catalogue effect on; the load average is printed
  because the machine is shared;
* what each catalogue effect costs alone on top of the paper's effects, in ns per
  output sample: the plants of the paper model and of each effect alone advance
  in turn, 1000 samples each, and the cost is the median over these chunks of an
  effect's chunk time minus the paper model's next to it (immune to the machine's
  speed changing from second to second), so a user sees where the all-effects
  time goes;
* the RK4 error against a tight solve_ivp solution (DOP853, rtol 1e-10) on a
  ``--match-s`` window, and the fastest solve_ivp run (RK45/DOP853, plain-Python
  or compiled RHS, rtol swept) whose error is no larger: the accuracy at which
  they were matched, and the speed ratio.

``--against REF`` compares builds instead: this one and REF (a git ref of the
repository in the working directory, or a source tree holding ``gear_model/``
and ``config/``), both loaded in each of ``--rounds`` child processes
(:mod:`gear_bench.commands.kernel_timing`), their plants advanced in turn chunk by
chunk, so that a change of the machine's speed hits both; it prints the median
speed ratio of neighbouring chunks with its quartiles and calls out a drop of more
than ``DROP_LIMIT``.
"""
from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

RTOL_SWEEP = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
#: The catalogue effects switched on for the all-effects case, with the parameters that are not
#: their defaults: ``(name, parameters)``.
CATALOGUE_EFFECTS = (('pinion_runout', {}), ('wheel_runout', {}), ('tooth_defect', {}), ('sliding_friction', {}),
                     ('profile_error', {'amplitudes_m': [1e-6, 5e-7, 2e-7], 'phases_rad': [0.0, 0.5, 1.0]}),
                     ('input_shaft_compliance', {}))
#: A build slower than the reference by more than this fraction is called out (--against).
DROP_LIMIT = 0.05
_KERNEL_CASES = (('paper', 'paper effects'), ('all_effects', 'every catalogue effect'))


def _timed(fn, repeats):
    """(wall times, process CPU times) of ``repeats`` calls [s]."""
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        cpu.append(time.process_time() - start_cpu)
        wall.append(time.perf_counter() - start)
    return wall, cpu


def _solve(model, duration_s, rpm, torque, fs, rtol, method, compiled, max_step=np.inf):
    """(wall time of solve_ivp alone [s], DTE at the samples [m], nfev)."""
    from scipy.integrate import solve_ivp

    from gear_model.physics.dynamics import static_rolling_state
    from gear_model.physics.reference import CompiledRHS, ReferenceRHS
    spec = model.build_spec(torque, rpm)
    w1 = rpm * math.pi / 30.0
    y0 = static_rolling_state(spec, w1, torque)
    load = torque * spec.geometry.z2 / spec.geometry.z1
    cls = CompiledRHS if compiled else ReferenceRHS
    rhs = cls(spec, torque, load, w1, y0[4] if spec.motor_inertia_kg_m2 > 0 else y0[0])
    rhs(0.0, y0)                                   # compile / warm up outside the timing
    t_eval = np.arange(int(round(duration_s * fs))) / fs
    atol = rtol * 1e-3 * np.array([1.0, 1.0, 1e3, 1e3, 1.0, 1e3])
    start = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), y0, method=method, t_eval=t_eval, rtol=rtol,
                    atol=atol, max_step=max_step)
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(sol.message)
    g = spec.geometry
    return wall, g.rb1 * sol.y[0] - g.rb2 * sol.y[1], int(sol.nfev)


def _effect_costs(model, seconds):
    """ns per sample each catalogue effect adds alone to ``model`` at the benchmark's operating point: the
    median over chunks of its plant's chunk time minus the paper plant's next to it
    (:func:`kernel_timing.interleaved_walls`, ``seconds`` simulated seconds each)."""
    from gear_bench.commands import kernel_timing
    from gear_model.physics import dynamics
    plants = [kernel_timing.warm_plant(dynamics, model)] + [
        kernel_timing.warm_plant(dynamics, model.with_effect(name, **parameters))
        for name, parameters in CATALOGUE_EFFECTS]
    walls = kernel_timing.interleaved_walls(plants, seconds)
    return {name: statistics.median(w - p for w, p in zip(walls[i + 1], walls[0])) / kernel_timing.CHUNK_SAMPLES
            * 1e9 for i, (name, _) in enumerate(CATALOGUE_EFFECTS)}


def measure(model_path=None, seconds=1.0, repeats=5, match_s=0.1, rpm=600.0, torque=10.0,
            fs=50_000):
    """All benchmark figures as a JSON-ready dict."""
    from gear_bench.commands.paper_check import default_model_path
    from gear_model.physics.dynamics import simulate
    from gear_model.physics.model import GearPairModel
    path = model_path or default_model_path()
    model = GearPairModel.from_yaml(path)
    full = model
    for name, parameters in CATALOGUE_EFFECTS:
        full = full.with_effect(name, **parameters)
    out = {'model_file': path, 'effects': list(model.effect_names), 'sample_rate_hz': fs,
           'pinion_speed_rpm': rpm, 'input_torque_nm': torque,
           'load_average_1min_at_start': os.getloadavg()[0], 'cpu_count': os.cpu_count()}
    for label, m in (('paper', model), ('all_effects', full)):
        simulate(m, 0.01, rpm, torque, fs)          # JIT compile (cached on disk) + spec build
        times, cpu = _timed(lambda: simulate(m, seconds, rpm, torque, fs), repeats)
        med = statistics.median(times)
        out['rk4_' + label] = {
            'simulated_s': seconds, 'wall_s_median': med, 'wall_s_min': min(times),
            'cpu_s_median': statistics.median(cpu),
            'real_time_factor_median': seconds / med, 'real_time_factor_best': seconds / min(times),
            'real_time_factor_cpu': seconds / statistics.median(cpu),
            'ns_per_output_sample': min(times) / (seconds * fs) * 1e9,
            'substeps': simulate(m, 0.001, rpm, torque, fs).substeps,
        }
    out['effect_cost_ns_per_sample'] = _effect_costs(model, seconds * repeats)
    # accuracy-matched comparison on the paper case
    _, truth, truth_nfev = _solve(model, match_s, rpm, torque, fs, 1e-10, 'DOP853', True,
                                  max_step=1.0 / fs)
    scale = float(np.std(truth))

    def rel_err(dte):
        return float(np.sqrt(np.mean((dte - truth) ** 2)) / scale)

    rk4_times, _ = _timed(lambda: simulate(model, match_s, rpm, torque, fs), repeats)
    rk4_err = rel_err(simulate(model, match_s, rpm, torque, fs)['dte[m]'])
    rk4_wall = statistics.median(rk4_times)
    runs = []
    for compiled in (False, True):
        for method in ('RK45', 'DOP853'):
            for rtol in RTOL_SWEEP:
                wall, dte, nfev = _solve(model, match_s, rpm, torque, fs, rtol, method, compiled)
                err = rel_err(dte)
                runs.append({'method': method, 'rhs': 'compiled' if compiled else 'python',
                             'rtol': rtol, 'wall_s': wall, 'nfev': nfev,
                             'dte_rms_error_rel': err})
                if err <= rk4_err:
                    break                            # tighter rtol only costs more
    matched = [r for r in runs if r['dte_rms_error_rel'] <= rk4_err]
    best = min(matched, key=lambda r: r['wall_s']) if matched else None
    out['load_average_1min_at_end'] = os.getloadavg()[0]
    out['matched'] = {
        'window_s': match_s,
        'truth': 'solve_ivp DOP853 rtol 1e-10, max_step 1 sample, compiled RHS, nfev {}'.format(
            truth_nfev),
        'error_metric': 'RMS of the DTE error / standard deviation of the true DTE',
        'rk4_dte_rms_error_rel': rk4_err, 'rk4_wall_s': rk4_wall,
        'solve_ivp_runs': runs, 'solve_ivp_best_matched': best,
        'speedup_vs_solve_ivp': best['wall_s'] / rk4_wall if best else None,
        'speedup_vs_solve_ivp_python_rhs': min(
            (r['wall_s'] for r in matched if r['rhs'] == 'python'), default=math.nan) / rk4_wall,
    }
    return out


def format_report(r):
    """Side-by-side text of :func:`measure`'s result."""
    lines = ['benchmark: {} at {:g} rpm, {:g} N m, {:g} kHz output (effects: {})'.format(
        r['model_file'], r['pinion_speed_rpm'], r['input_torque_nm'], r['sample_rate_hz'] / 1e3,
        ', '.join(r['effects']))]
    for label, name in (('rk4_paper', 'RK4 numba, paper effects'),
                        ('rk4_all_effects', 'RK4 numba, every catalogue effect')):
        v = r[label]
        lines.append('{:<36} real-time factor {:5.0f}x median wall, {:5.0f}x best wall, {:5.0f}x '
                     'CPU time; {:.0f} ns/sample (best); {} RK4 step(s)/sample'.format(
                         name, v['real_time_factor_median'], v['real_time_factor_best'],
                         v['real_time_factor_cpu'], v['ns_per_output_sample'], v['substeps']))
    lines.append('each effect alone on top of the paper effects, added ns/sample (median over chunks run in turn '
                 'with the paper model): ' + ', '.join(
        '{} {:+.0f}'.format(name, ns) for name, ns in r['effect_cost_ns_per_sample'].items()))
    lines.append('machine: {} cores, 1-min load average {:.2f} at start, {:.2f} at end (shared machine: '
                 'wall figures include waiting for a core)'.format(
                     r['cpu_count'], r['load_average_1min_at_start'], r['load_average_1min_at_end']))
    m = r['matched']
    lines.append('matched accuracy on {:g} s ({}; {}):'.format(m['window_s'], m['truth'],
                                                              m['error_metric']))
    lines.append('  {:<34} error {:.2e}  wall {:.4f} s  real-time factor {:.0f}x'.format(
        'RK4 numba', m['rk4_dte_rms_error_rel'], m['rk4_wall_s'], m['window_s'] / m['rk4_wall_s']))
    b = m['solve_ivp_best_matched']
    if b:
        lines.append('  {:<34} error {:.2e}  wall {:.4f} s  real-time factor {:.2f}x  ({} evals)'.format(
            'solve_ivp {} rtol {:g} ({} RHS)'.format(b['method'], b['rtol'], b['rhs']),
            b['dte_rms_error_rel'], b['wall_s'], m['window_s'] / b['wall_s'], b['nfev']))
        lines.append('  speed-up RK4 / fastest matched solve_ivp: {:.0f}x   (vs plain-Python RHS: '
                     '{:.0f}x)'.format(m['speedup_vs_solve_ivp'], m['speedup_vs_solve_ivp_python_rhs']))
    else:
        lines.append('  no solve_ivp run reached the RK4 accuracy in the rtol sweep')
    return '\n'.join(lines)


def _source_tree(ref, workdir):
    """The source tree of ``ref``: a directory holding gear_model/, or a git ref exported to ``workdir``."""
    if os.path.isdir(os.path.join(ref, 'gear_model')):
        return os.path.abspath(ref)
    try:
        top = subprocess.run(['git', 'rev-parse', '--show-toplevel'], capture_output=True, text=True, check=True)
        commit = subprocess.run(['git', 'rev-parse', '--verify', ref + '^{commit}'], capture_output=True, text=True,
                                check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError) as exc:
        raise ValueError('--against %r: neither a directory holding gear_model/ nor a git ref of the repository '
                         'in the working directory (%s); fix: run from the gear_bench checkout or give a source '
                         'tree' % (ref, getattr(exc, 'stderr', '') or exc)) from None
    tree = os.path.join(workdir, commit[:12])
    os.makedirs(tree)
    archive = subprocess.run(['git', '-C', top.stdout.strip(), 'archive', '--format=tar', commit],
                             capture_output=True, check=True).stdout
    subprocess.run(['tar', '-x', '-C', tree], input=archive, check=True)
    return tree


def _time_builds(roots, seconds):
    """One child process timing the builds in ``roots`` side by side (:mod:`kernel_timing`)."""
    child = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'kernel_timing.py')
    done = subprocess.run([sys.executable, child, str(seconds)] + list(roots), capture_output=True, text=True,
                          input=json.dumps(CATALOGUE_EFFECTS), timeout=1800)
    if done.returncode != 0:
        raise RuntimeError('timing the builds in %s failed: %s' % (', '.join(roots), done.stderr.strip()[-2000:]))
    return json.loads(done.stdout.strip().splitlines()[-1])


def compare_builds(ref, seconds=1.0, repeats=5, rounds=3):
    """This build against ``ref``: JSON-ready dict.

    ``rounds`` child processes each hold both builds and advance their plants in turn, chunk by chunk
    (:mod:`gear_bench.commands.kernel_timing`), ``seconds * repeats`` simulated seconds per build and
    case; the builds load in the opposite order every round. The speed ratio is the median over all
    chunks of the reference's chunk time over this build's (the chunk run next to it), with its
    quartiles; ns per sample are the medians over the chunks.
    """
    import gear_model

    from gear_bench.commands.kernel_timing import CHUNK_SAMPLES, chunk_count
    chunks = int(rounds) * chunk_count(seconds * repeats)
    if chunks < 4:
        raise ValueError('--rounds %d x --seconds %g x --repeats %d give %d chunks of %d samples per build; fix: at '
                         'least 4 for the quartiles (the defaults give 750)' % (
                             rounds, seconds, repeats, chunks, CHUNK_SAMPLES))
    here = os.path.dirname(os.path.dirname(os.path.abspath(gear_model.__file__)))
    with tempfile.TemporaryDirectory(prefix='gear_bench_against_') as workdir:
        trees = {'this build': here, ref: _source_tree(ref, workdir)}
        names = list(trees)
        runs = []
        for k in range(int(rounds)):
            order = names if k % 2 == 0 else names[::-1]
            timing = _time_builds([trees[name] for name in order], seconds * repeats)
            runs.append({name: tree for name, tree in zip(order, timing['trees'])})
    ratios = {case: [] for case, _ in _KERNEL_CASES}
    for run in runs:
        for case in ratios:
            ratios[case].extend(r / t for r, t in zip(run[ref][case + '_chunk_wall_s'],
                                                      run['this build'][case + '_chunk_wall_s']))
    median = {name: {case: statistics.median(wall for run in runs for wall in run[name][case + '_chunk_wall_s'])
                     / CHUNK_SAMPLES * 1e9 for case, _ in _KERNEL_CASES} for name in names}
    quartiles = {case: statistics.quantiles(values, n=4) for case, values in ratios.items()}
    ratio = {case: q[1] for case, q in quartiles.items()}
    return {'reference': ref, 'rounds': int(rounds), 'simulated_s_per_round': seconds * repeats,
            'chunk_samples': CHUNK_SAMPLES, 'chunks_per_round': timing['chunks'],
            'gear_model': {name: runs[0][name]['gear_model'] for name in names},
            'median_ns_per_sample': median, 'speed_ratio_this_over_reference': ratio,
            'speed_ratio_quartiles': {case: [q[0], q[2]] for case, q in quartiles.items()},
            'slower_than_reference': [case for case in ratio if ratio[case] < 1.0 - DROP_LIMIT],
            'load_average_1min_at_end': os.getloadavg()[0], 'cpu_count': os.cpu_count()}


def format_comparison(r):
    """Text of :func:`compare_builds`'s result."""
    lines = ['benchmark: this build against %s, %d child processes holding both, %d chunks of %d samples per build '
             'and case in each, alternating; 600 rpm, 10 N m, 50 kHz' % (
                 r['reference'], r['rounds'], r['chunks_per_round'], r['chunk_samples'])]
    for case, name in _KERNEL_CASES:
        this, other = r['median_ns_per_sample']['this build'][case], r['median_ns_per_sample'][r['reference']][case]
        low, high = r['speed_ratio_quartiles'][case]
        lines.append('  {:<24} this build {:6.0f} ns/sample ({:4.0f}x real time), {} {:6.0f} ns/sample ({:4.0f}x): '
                     'speed ratio {:.3f} (quartiles {:.3f}-{:.3f}){}'.format(
                         name, this, 2e4 / this, r['reference'], other, 2e4 / other,
                         r['speed_ratio_this_over_reference'][case], low, high,
                         '  <-- SLOWER by more than %.0f %%' % (100 * DROP_LIMIT)
                         if case in r['slower_than_reference'] else ''))
    lines.append('machine: {} cores, 1-min load average {:.2f} at the end'.format(r['cpu_count'],
                                                                                r['load_average_1min_at_end']))
    return '\n'.join(lines)


def add_arguments(parser):
    """CLI options."""
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    parser.add_argument('--model', default=None, help='model YAML (default config/models/paper.yaml)')
    parser.add_argument('--seconds', type=float, default=1.0, help='simulated seconds per RK4 repeat')
    parser.add_argument('--repeats', type=int, default=5, help='repeats (median reported)')
    parser.add_argument('--match-s', type=float, default=0.1,
                        help='window of the accuracy-matched solve_ivp comparison [s]')
    parser.add_argument('--against', metavar='REF', default=None,
                        help='compare the kernel with another build: a git ref of the repository in the working '
                             'directory or a source tree holding gear_model/ and config/')
    parser.add_argument('--rounds', type=int, default=3,
                        help='--against: child processes, each timing both builds (--seconds x --repeats simulated '
                             'seconds per build and case)')


def run(args):
    """Measure and print."""
    if args.against:
        try:
            result = compare_builds(args.against, args.seconds, args.repeats, args.rounds)
        except (ValueError, RuntimeError, subprocess.CalledProcessError) as exc:
            print('gear-bench benchmark: error: %s' % exc, file=sys.stderr)
            return 2
        report = format_comparison
    else:
        result = measure(args.model, args.seconds, args.repeats, args.match_s)
        report = format_report
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write('\n')
    else:
        print(report(result))
    return 0
