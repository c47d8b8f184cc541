"""`gear-bench up`: start the whole bench suite as separate processes and stop it cleanly.

SIGINT and SIGTERM stop it (also when it was started with SIGINT ignored, as a
background job of a script is); SIGUSR1 prints the stack of every thread of the
launcher to stderr (faulthandler, like the nodes; docs/reliability.md).
"""
import faulthandler
import signal
import sys

from gear_bench.launcher import SETPOINT_MODES, SUITE, Bench, BenchError


def add_arguments(p):
    p.add_argument('--scenario', default='paper',
                   help='scenario name in config/scenarios/ or a YAML path (default: paper)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='bench time to run [s] (default: the scenario program; inf = until Ctrl-C)')
    p.add_argument('--record', metavar='BAG', default=None, help='record a bag into this new directory')
    p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap', help='bag storage (default mcap)')
    p.add_argument('--speed-up', metavar='X', default=None,
                   help="/clock lockstep at X times real time; 'max' or 0 = as fast as possible "
                        "(default: real time, no lockstep)")
    p.add_argument('--with-truth', action='store_true',
                   help='also record <ns>/truth/** (ground truth, marked so in the bag)')
    p.add_argument('--namespace', default='/bench', metavar='NS', help='bench namespace (default /bench)')
    p.add_argument('--setpoints', choices=SETPOINT_MODES, default='program',
                   help='program: drive/brake run the scenario program (deterministic); '
                        'topic: the launcher publishes the program as setpoint topics; '
                        'external: drive/brake follow only drive/setpoint_rpm, brake/setpoint_nm, '
                        'brake/setpoint_a from any node, until Ctrl-C unless --duration (default program)')
    p.add_argument('--nodes', default=None, help='comma-separated subset of: ' + ', '.join(SUITE))
    p.add_argument('--predictor', metavar='MODEL', default=None,
                   help='also run the model node as a live predictor with this model YAML '
                        '(namespace <NS>_predictor; the analyzer publishes residual metrics)')
    p.add_argument('--log-dir', default=None, help='directory of the node logs (default: a new temp dir)')
    p.add_argument('--dashboard', nargs='?', type=int, const=8080, default=None, metavar='PORT',
                   help='also serve the live dashboard on http://127.0.0.1:PORT/ (default port 8080)')
    p.add_argument('--foxglove', nargs='?', type=int, const=8765, default=None, metavar='PORT',
                   help='also serve the bench topics to Foxglove on ws://127.0.0.1:PORT (default 8765)')
    p.add_argument('--host', default='127.0.0.1',
                   help='address the dashboard and Foxglove servers bind (default 127.0.0.1; docs/dashboard.md)')
    p.add_argument('--allow-control', action='store_true',
                   help='let the dashboard and Foxglove clients send drive/brake setpoints (interlocks apply)')
    p.add_argument('--effects-dir', metavar='DIR', action='append', default=[],
                   help='load the effect files (*.py) in DIR besides the catalogue, in the plant and the '
                        'predictor (repeatable; docs/effects.md)')


def viewers(args):
    """The viewer processes ``--dashboard`` and ``--foxglove`` ask for, with their parameters."""
    out = {}
    for name, port in (('dashboard', args.dashboard), ('foxglove_bridge', args.foxglove)):
        if port is not None:
            out[name] = {'port': port, 'host': args.host, 'allow_control': bool(args.allow_control)}
    return out


def run(args):
    def on_signal(signum, frame):
        raise KeyboardInterrupt

    try:
        bench = Bench(scenario=args.scenario, duration_s=args.duration, record=args.record,
                      speed_up=args.speed_up, with_truth=args.with_truth, namespace=args.namespace,
                      nodes=args.nodes.split(',') if args.nodes else None, setpoints=args.setpoints,
                      storage=args.storage, log_dir=args.log_dir, predictor=args.predictor,
                      effects_dirs=args.effects_dir, viewers=viewers(args))
    except (BenchError, ValueError, FileNotFoundError) as exc:
        print('gear-bench up: %s' % exc, file=sys.stderr)
        return 2
    mode = 'real time' if not bench.lockstep else (
        'lockstep, as fast as possible' if bench.speed_up == 0 else 'lockstep x%g' % bench.speed_up)
    setpoints = {'program': 'setpoints from the scenario program', 'topic': 'the launcher publishes the setpoints',
                 'external': 'setpoints from any node on %s/drive/setpoint_rpm, brake/setpoint_nm, brake/setpoint_a'
                             % bench.namespace.rstrip('/')}[bench.setpoints]
    print('gear-bench up: scenario %s (%s), %s, %s, %s, namespace %s, logs in %s' % (
        args.scenario, bench.scenario.description,
        'until Ctrl-C' if bench.duration_s == float('inf') else '%g s bench time' % bench.duration_s, setpoints,
        mode, bench.namespace, bench.log_dir), flush=True)
    # SIGINT explicitly too: started in the background by a script (`cmd &`, nohup) the process
    # inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler of its own
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    error = None
    try:
        bench.start()
        print('started: %s' % ', '.join('%s (pid %d)' % (n, p.pid) for n, p in bench.processes.items()),
              flush=True)
        bench.wait()
    except KeyboardInterrupt:
        print('gear-bench up: interrupted, stopping', flush=True)
    except BenchError as exc:
        error = str(exc)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):   # a second Ctrl-C must not cut the ordered stop short
            signal.signal(sig, signal.SIG_IGN)
        bench.stop()
    failures = bench.failures() + (bench.recording_problems() if bench.record and not error else [])
    if bench.record:
        print('bag %s:' % bench.record)
        for topic, c in sorted(bench.recorder_counts().items()):
            print('  %-36s %7d messages, %d missing blocks%s' % (
                topic, c['received'], c['missing_blocks'], ' (TRUTH)' if c['truth'] else ''))
    for warning in bench.teardown_deadlines():
        print('gear-bench up: WARNING: %s' % warning, file=sys.stderr)
    if error or failures:
        print('gear-bench up: FAILED: %s' % '\n  '.join(([error] if error else []) + failures), file=sys.stderr)
        return 1
    print('gear-bench up: stopped cleanly at bench time %.2f s' % (bench.bench_time_s or 0.0))
    return 0
