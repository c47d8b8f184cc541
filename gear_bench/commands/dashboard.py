"""`gear-bench dashboard [--port 8080] [--namespace /bench] [--host H] [--allow-control] [--bag BAG [--rate X]]`.

Live: the dashboard node (gear_bench/nodes/dashboard.py) on the bench
topics of ``--namespace``; open the printed address in a browser. With
``--bag``: the bag replayed into the same page, with play, pause and seek.
Served on 127.0.0.1 unless ``--host`` says otherwise (then anyone who can
reach that address sees the bench's measurements, and with
``--allow-control`` can send setpoints: docs/dashboard.md).
"""
import signal
import sys
import threading

from gear_bench.dashboard.replay import BagReplay, ReplayError
from gear_bench.dashboard.server import DashboardServer
from gear_bench.dashboard.state import DashboardState


def add_arguments(p):
    p.add_argument('--port', type=int, default=8080, help='TCP port (default %(default)s; 0 = any free port)')
    p.add_argument('--host', default='127.0.0.1',
                   help='address to serve on (default 127.0.0.1, this machine only; see docs/dashboard.md)')
    p.add_argument('--namespace', default='/bench', metavar='NS', help='bench namespace (default /bench)')
    p.add_argument('--predictor-namespace', default='', metavar='NS',
                   help='namespace of a running predictor (gear-bench up --predictor: <NS>_predictor)')
    p.add_argument('--allow-control', action='store_true',
                   help='accept drive and brake setpoints from the page (the interlocks still apply)')
    p.add_argument('--update-rate', type=float, default=5.0, metavar='HZ', help='page updates per second (default 5)')
    p.add_argument('--bag', default=None, metavar='BAG', help='replay this bag instead of the live bench')
    p.add_argument('--rate', type=float, default=1.0, metavar='X', help='replay speed, x bench time (default 1)')


def _replay(args):
    state = DashboardState(clock='bag')
    try:
        replay = BagReplay(args.bag, state, args.rate)
        server = DashboardServer(state, args.host, args.port, args.update_rate, replay=replay,
                                 extra=lambda: {'replay': replay.status()})
    except ReplayError as exc:
        print('gear-bench dashboard: error: %s' % exc, file=sys.stderr)
        return 2
    except OSError as exc:
        print('gear-bench dashboard: error: --port %d on %s: %s' % (args.port, args.host, exc.strerror),
              file=sys.stderr)
        return 2
    for w in replay.warnings:
        print('gear-bench dashboard: warning: %s' % w, file=sys.stderr)
    replay.start()
    replay.play()
    server.start()
    print('dashboard: %s (replaying %s, %.1f s, x%g)' % (server.url, args.bag, replay.status()['end_s'], args.rate),
          flush=True)
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    done.wait()
    replay.close()
    server.close()
    return 0


def run(args):
    if args.bag:
        return _replay(args)
    from gear_bench.nodes.dashboard import DashboardNode
    from gear_bench.node_support.common import run_node
    ros_args = ['--ros-args', '-r', '__ns:=' + args.namespace, '-p', 'port:=%d' % args.port,
                '-p', 'host:=%s' % args.host, '-p', 'allow_control:=%s' % ('true' if args.allow_control else 'false'),
                '-p', 'update_rate_hz:=%r' % float(args.update_rate),
                '-p', 'predictor_namespace:=%s' % (args.predictor_namespace or "''")]
    return run_node(DashboardNode, ['gear-bench-dashboard'] + ros_args)
