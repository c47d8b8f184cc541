"""`gear-bench benchmark bench`: CPU per node in real time at 50 kHz, and the lockstep speed-up.

1. Real time: the whole suite with the recorder for ``--duration`` s of bench
   time; CPU % of each node process from /proc/<pid>/stat (utime + stime over
   the wall time from 1 s of bench time to the end of the integration), overrun / lag / late-command counters
   from the nodes' status topics, recorder counts (missing blocks) and the
   analyzer's ``dropped_blocks``: both are drops; and the analyzer's own count of the CPU its
   condition-indicator updates take (``indicators_cpu_percent_of_core`` on analysis/metrics).
2. Lockstep, speed_up 0 (as fast as possible): bench seconds per wall second
   from gear_pair/status (bench time vs wall receive time, after 1 s of bench
   time), and the recorder's missing blocks. If
   blocks were dropped, retried at a bounded speed-up (half the achieved one).
3. Recorder alone: the five measured block topics published from this process
   at ``--recorder-factor`` times full rate (100 blocks/s each) for 3 s;
   blocks recorded vs published.
With ``--dashboard``: the real-time run twice, side by side, without and with
the dashboard (``up --dashboard``) and a headless Chromium showing it: the
dashboard's and the browser's CPU, the overruns and drops of both runs, the
page's update rate and its latency from acquisition to drawn (the newest
sample's bench time, which in real time is this machine's clock, against the
browser's clock when the frame is drawn), then exits.

4. Message cost: one truth/plant-sized block (500 x 12 float64) published from
   this process at 1 kHz to a sink process spinning the EventsExecutor as the
   nodes do; CPU per message of the publisher (less the same sleep loop without
   publishing) and of the sink. This is the floor under every node's figure.
"""
import resource
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray

import gear_bench
from gear_bench.node_support.common import BenchNode, SideNode
from gear_bench.bags import recording
from gear_bench.launcher import BLOCK_TOPICS, Bench, BenchError
from gear_bench.node_support.ros_io import BLOCK_QOS, block_to_msg
from gear_model.bench import blocks

CLK_TCK = os.sysconf('SC_CLK_TCK')
#: status topics whose overrun / lag / late-command / dropped-block counters are reported
STATUS_TOPICS = ('gear_pair/status', 'drive/status', 'brake/status', 'analysis/metrics')
COUNTERS = ('overrun', 'lag[', 'late_', 'dropped_blocks')


def add_arguments(p):
    p.add_argument('--duration', type=float, default=10.0, metavar='S',
                   help='bench time of each run [s] (default 10)')
    p.add_argument('--scenario', default='paper', help='scenario (default paper)')
    p.add_argument('--recorder-factor', type=float, default=10.0, metavar='X',
                   help='recorder throughput test at X times full rate (default 10)')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')
    p.add_argument('--dashboard', action='store_true',
                   help='only the real-time run, without and with the dashboard and a headless browser')


def cpu_seconds(pid):
    """utime + stime of process ``pid`` [s]."""
    with open('/proc/%d/stat' % pid) as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _tree_cpu(browser):
    """{pid: CPU seconds} of the browser's processes alive now."""
    out = {}
    for pid in browser.pids():
        try:
            out[pid] = cpu_seconds(pid)
        except OSError:
            pass
    return out


class Monitor:
    """rclpy node (own context and thread, wall clock): the last status of every node and
    (wall receive time, bench time) of every gear_pair status.

    It subscribes to the low-rate status topics only (no block topic, no /clock), so that the
    measurement does not load the suite it measures.
    """

    def __init__(self, namespace):
        self._side = SideNode('bench_benchmark', namespace, executor_class=SingleThreadedExecutor)
        self.node = self._side.node
        self.status = {}
        self.bench_time_samples = []       # (wall monotonic [s], gear_pair bench time [s])
        for topic in STATUS_TOPICS:
            self.node.create_subscription(DiagnosticArray, topic,
                                          lambda m, t=topic: self._on_status(t, m), 10)
        self._side.start()

    def _on_status(self, topic, msg):
        self.status[topic] = msg
        if topic == 'gear_pair/status':
            values = {kv.key: kv.value for st in msg.status for kv in st.values}
            if 'bench_time[s]' in values:
                self.bench_time_samples.append((time.monotonic(), float(values['bench_time[s]'])))

    def counters(self):
        """{status topic: {key: value}} of the overrun / lag / late counters last reported."""
        out = {}
        for topic, msg in self.status.items():
            for st in msg.status:
                vals = {kv.key: kv.value for kv in st.values if any(c in kv.key for c in COUNTERS)}
                if vals:
                    out[topic] = vals
        return out

    def metric(self, key):
        """The analyzer's last reported ``key`` on analysis/metrics (None if not reported)."""
        msg = self.status.get('analysis/metrics')
        values = {kv.key: kv.value for st in (msg.status if msg else ()) for kv in st.values}
        return float(values[key]) if key in values else None

    def speed_up(self, duration_s, warm_up_s=1.0):
        """Bench seconds per wall second between bench time ``warm_up_s`` and the end of the run."""
        s = [x for x in self.bench_time_samples if warm_up_s <= x[1] < duration_s - 1e-9]
        if len(s) < 2 or s[-1][0] == s[0][0]:
            return None
        return (s[-1][1] - s[0][1]) / (s[-1][0] - s[0][0])

    def close(self):
        self._side.close()


def _drops(bench):
    counts = bench.recorder_counts()
    ns = bench.namespace.rstrip('/')
    topics = [ns + '/' + BLOCK_TOPICS[n] for n in bench.nodes if n in BLOCK_TOPICS]
    return {t: {'received': counts.get(t, {}).get('received', 0),
                'missing_blocks': counts.get(t, {}).get('missing_blocks'),
                'first_seq': counts.get(t, {}).get('first_seq')} for t in topics}


def _run(scenario, duration_s, speed_up, workdir, tag, dashboard=False):
    from gear_bench.dashboard.browser import Browser, free_port
    port = free_port()
    bench = Bench(scenario=scenario, duration_s=duration_s, record=os.path.join(workdir, tag),
                  speed_up=speed_up, log_dir=os.path.join(workdir, tag + '_logs'),
                  viewers={'dashboard': {'port': port}} if dashboard else None)
    monitor = Monitor(bench.namespace)
    browser = None
    page = None
    try:
        bench.start()
        if dashboard:
            browser = Browser('http://127.0.0.1:%d/' % port, workdir)
        deadline = time.monotonic() + 120
        while (bench.bench_time_s or 0.0) < min(1.0, duration_s / 2):
            bench.check()
            if time.monotonic() > deadline:
                raise BenchError('the plant did not start within 120 s; logs in %s' % bench.log_dir)
            time.sleep(0.05)
        t_a = time.monotonic()
        cpu_a = {n: cpu_seconds(p.pid) for n, p in bench.processes.items()}
        if browser is not None:
            updates_a = browser.evaluate('dashboard.updates') or 0
            browser_a = _tree_cpu(browser)
        # CPU over the integration only: until the plant reaches the duration (not the drain after it)
        deadline = time.monotonic() + max(120.0, 5 * duration_s)
        while (bench.bench_time_s or 0.0) < duration_s - 1e-9 and time.monotonic() < deadline:
            bench.check()
            time.sleep(0.02)
        t_b = time.monotonic()
        cpu = {n: round(100.0 * (cpu_seconds(p.pid) - cpu_a[n]) / (t_b - t_a), 1)
               for n, p in bench.processes.items()}
        if browser is not None:
            lat = sorted(browser.evaluate('dashboard.latencies_s.slice(-200)') or [])
            browser_b = _tree_cpu(browser)
            used = sum(v - browser_a.get(pid, 0.0) for pid, v in browser_b.items())
            page = {'browser_cpu_percent': round(100.0 * used / (t_b - t_a), 1),
                    'updates_per_s': round(((browser.evaluate('dashboard.updates') or 0) - updates_a) / (t_b - t_a), 2),
                    'latency_median_s': lat[len(lat) // 2] if lat else None,
                    'latency_p95_s': lat[int(0.95 * (len(lat) - 1))] if lat else None,
                    'latency_max_s': lat[-1] if lat else None, 'latency_samples': len(lat),
                    'page_errors': browser.evaluate('dashboard.errors')}
        bench.wait(timeout_s=max(120.0, 5 * duration_s))
        counters = monitor.counters()
        speed = monitor.speed_up(duration_s)
    finally:
        if browser is not None:
            browser.close()
        monitor.close()
        bench.stop()
    if bench.failures():
        raise BenchError('; '.join(bench.failures()))
    drops = _drops(bench)
    analyzer_drops = int(counters.get('analysis/metrics', {}).get('dropped_blocks', 0))
    indicators = monitor.metric('indicators_cpu_percent_of_core')
    return {'indicators_cpu_percent_of_core': None if indicators is None else round(indicators, 2), 'cpu_percent': cpu, 'cpu_total_percent': round(sum(cpu.values()), 1),
            'status_counters': counters, 'recorder': drops, 'analyzer_dropped_blocks': analyzer_drops,
            'dropped_blocks': sum(d['missing_blocks'] or 0 for d in drops.values()) + analyzer_drops,
            'measured_speed_up': None if speed is None else round(speed, 2), 'page': page}


def _child_env():
    """Environment of a child process of this benchmark: this package on the path, local discovery."""
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(gear_bench.__file__))))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


def recorder_throughput(factor, workdir, seconds=3.0):
    """Recorder process fed the measured block topics at ``factor`` x 100 blocks/s each."""
    ns = '/recorder_benchmark'
    bag = os.path.join(workdir, 'recorder_x%g' % factor)
    env = _child_env()
    rec = subprocess.Popen([sys.executable, '-m', 'gear_bench.nodes.recorder', '--ros-args', '-r', '__ns:=' + ns,
                            '-p', 'bag_path:=' + bag], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = BenchNode('recorder_benchmark_publisher', namespace=ns, context=context)
    try:
        channels = {'daq/encoders': 4, 'daq/torque': 4, 'daq/accel': 2, 'drive/block': 3, 'brake/block': 2}
        pubs = {t: node.create_publisher(Float64MultiArray, t, BLOCK_QOS) for t in channels}
        deadline = time.monotonic() + 60
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            if time.monotonic() > deadline or rec.poll() is not None:
                raise BenchError('recorder benchmark: the recorder did not subscribe within 60 s')
            time.sleep(0.05)
        time.sleep(0.5)
        n = int(seconds * 100 * factor)
        data = {t: np.zeros((1 if t.endswith('/block') else 500, c)) for t, c in channels.items()}
        names = {t: ['c%d[-]' % i for i in range(c)] for t, c in channels.items()}
        msgs = [{t: block_to_msg(k * 10_000_000, 50_000, k, names[t], data[t]) for t in channels} for k in range(n)]
        start = time.monotonic()
        for k in range(n):
            for t in channels:
                pubs[t].publish(msgs[k][t])
            delay = start + (k + 1) / (100.0 * factor) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        achieved = n / (100.0 * (time.monotonic() - start))
        time.sleep(1.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
    counts = (recording.read_sidecar(bag) or {}).get('topics', {})
    got = {t: counts.get(ns + '/' + t, {}).get('received', 0) for t in channels}
    return {'factor_requested': factor, 'factor_achieved': round(achieved, 2), 'published_per_topic': n,
            'recorded': got, 'lost': sum(n - g for g in got.values()), 'bag_mb': round(
                sum(os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag)) / 1e6, 1)}


MESSAGE_COST_TOPIC = '/bench_benchmark/message_cost'


def _message_sink(n_messages):
    """Sink process: take ``n_messages`` blocks as the nodes do, print CPU seconds per message."""
    from rclpy.experimental import EventsExecutor
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = BenchNode('message_cost_sink')
    marks = []

    def on_block(msg):
        np.frombuffer(msg.data)
        seq = blocks.parse_sample_label(msg.layout.dim[0].label)[2]
        if (seq == 0 and not marks) or (seq == n_messages - 1 and len(marks) == 1):
            marks.append(resource.getrusage(resource.RUSAGE_SELF))

    node.create_subscription(Float64MultiArray, MESSAGE_COST_TOPIC, on_block, BLOCK_QOS)
    executor = EventsExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 120
    while len(marks) < 2 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    if len(marks) == 2:
        a, b = marks
        print((b.ru_utime + b.ru_stime - a.ru_utime - a.ru_stime) / (n_messages - 1), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def message_cost(n_messages=3000, rate_hz=1000.0):
    """CPU per message [us] of a 500 x 12 float64 block: publisher and EventsExecutor subscriber."""
    env = _child_env()
    sink = subprocess.Popen([sys.executable, '-m', 'gear_bench.commands.bench_benchmark', '--message-sink',
                             str(n_messages)], env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = BenchNode('message_cost_source', context=context)
    pub = node.create_publisher(Float64MultiArray, MESSAGE_COST_TOPIC, BLOCK_QOS)
    data = np.random.default_rng(0).normal(size=(500, 12))
    names = ['c%d[-]' % i for i in range(12)]

    def paced(publish):
        """CPU seconds of this process over n_messages periods, publishing or not."""
        c0 = resource.getrusage(resource.RUSAGE_SELF)
        start = time.monotonic()
        for k in range(n_messages):
            if publish:
                pub.publish(block_to_msg(k * 10_000_000, 50_000, k, names, data))
            delay = start + (k + 1) / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        c1 = resource.getrusage(resource.RUSAGE_SELF)
        return c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime

    try:
        deadline = time.monotonic() + 60
        while pub.get_subscription_count() < 1:
            if time.monotonic() > deadline or sink.poll() is not None:
                raise BenchError('message cost: the sink did not subscribe within 60 s')
            time.sleep(0.05)
        time.sleep(0.5)
        idle = paced(False)
        busy = paced(True)
        out, _ = sink.communicate(timeout=60)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if sink.poll() is None:
            sink.kill()
    if not out.strip():
        raise BenchError('message cost: the sink did not receive every message')
    return {'messages': n_messages, 'rate_hz': rate_hz, 'values_per_message': data.size,
            'publish_us': round(1e6 * (busy - idle) / n_messages, 1),
            'receive_us': round(1e6 * float(out.strip()), 1)}


def _dashboard_run(args, workdir, result):
    """Real time without and with the dashboard and a browser, side by side (module docstring)."""
    try:
        result['without_dashboard'] = _run(args.scenario, args.duration, None, workdir, 'realtime')
        result['with_dashboard'] = _run(args.scenario, args.duration, None, workdir, 'realtime_dashboard',
                                        dashboard=True)
    except (BenchError, RuntimeError) as exc:
        print('bench-benchmark: %s' % exc)
        return 1
    if args.json:
        print(json.dumps(result, indent=1, sort_keys=True))
        return 0
    a, b = result['without_dashboard'], result['with_dashboard']
    page = b['page']
    print('bench-benchmark --dashboard: %g s bench time at 50 kHz real time per run, %d cores, runs in %s' % (
        args.duration, result['cores'], workdir))
    print('  suite CPU total: %.1f %% without, %.1f %% with the dashboard (dashboard %.1f %%, browser %.1f %%)' % (
        a['cpu_total_percent'], b['cpu_total_percent'], b['cpu_percent'].get('dashboard', 0.0),
        page['browser_cpu_percent']))
    print('  status counters without: %s' % json.dumps(a['status_counters'], sort_keys=True))
    print('  status counters with:    %s' % json.dumps(b['status_counters'], sort_keys=True))
    print('  dropped blocks: %d without, %d with' % (a['dropped_blocks'], b['dropped_blocks']))
    print('  page: %.2f updates/s; acquisition -> drawn latency median %s s, 95th percentile %s s, max %s s '
          '(%d frames); page errors %s' % (page['updates_per_s'], _fmt(page['latency_median_s']),
                                          _fmt(page['latency_p95_s']), _fmt(page['latency_max_s']),
                                          page['latency_samples'], page['page_errors']))
    return 0


def _fmt(v):
    return 'n/a' if v is None else '%.3f' % v


def run(args):
    workdir = tempfile.mkdtemp(prefix='gear_bench_benchmark_')
    result = {'cores': os.cpu_count(), 'duration_s': args.duration, 'workdir': workdir}
    if args.dashboard:
        return _dashboard_run(args, workdir, result)
    try:
        result['real_time'] = _run(args.scenario, args.duration, None, workdir, 'realtime')
        lock = _run(args.scenario, args.duration, 'max', workdir, 'lockstep_max')
        tries = [dict(lock, requested_speed_up='max')]
        while tries[-1]['dropped_blocks'] and len(tries) < 3 and tries[-1]['measured_speed_up']:
            x = round(tries[-1]['measured_speed_up'] / 2, 2)
            tries.append(dict(_run(args.scenario, args.duration, x, workdir, 'lockstep_%g' % x),
                              requested_speed_up=x))
        result['lockstep'] = tries
        ok = [t['measured_speed_up'] for t in tries if not t['dropped_blocks'] and t['measured_speed_up']]
        result['fastest_speed_up_without_drops'] = max(ok) if ok else None
        result['recorder_alone'] = recorder_throughput(args.recorder_factor, workdir)
        result['message_cost'] = message_cost()
    except BenchError as exc:
        print('bench-benchmark: %s' % exc)
        return 1
    if args.json:
        print(json.dumps(result, indent=1, sort_keys=True))
        return 0
    rt = result['real_time']
    print('bench-benchmark: %g s bench time per run, %d cores, runs in %s' % (args.duration, result['cores'], workdir))
    print('real time at 50 kHz (with recorder): CPU % per node (100 % = one core)')
    for n, c in rt['cpu_percent'].items():
        print('  %-14s %6.1f %%' % (n, c))
    print('  %-14s %6.1f %% of %d00 %%' % ('total', rt['cpu_total_percent'], result['cores']))
    print('  status counters: %s' % json.dumps(rt['status_counters'], sort_keys=True))
    plant = rt['status_counters'].get('gear_pair/status', {})
    if plant:
        print('  gear_pair: %s overrun(s) (%s at start-up), block lateness p99 %.1f ms, max %.1f ms' % (
            plant.get('overruns'), plant.get('startup_overruns'), 1e3 * float(plant.get('p99_lag[s]', 'nan')),
            1e3 * float(plant.get('max_lag[s]', 'nan'))))
    print('  dropped blocks (recorder + analyzer): %d' % rt['dropped_blocks'])
    print('  condition indicators (1 Hz updates, the analyzer\'s thread CPU time per bench time): %s %% '
          'of one core (target <= 5 %%)' % rt['indicators_cpu_percent_of_core'])
    for t in result['lockstep']:
        print('lockstep speed_up=%s: %s x real time, dropped blocks %d, CPU %% per node: %s, total %.1f %%' % (
            t['requested_speed_up'], t['measured_speed_up'], t['dropped_blocks'],
            ', '.join('%s %.0f' % kv for kv in t['cpu_percent'].items()), t['cpu_total_percent']))
    print('fastest lockstep speed-up without drops: %s x (target >= 10 x)' % result['fastest_speed_up_without_drops'])
    ra = result['recorder_alone']
    print('recorder alone at %s x full rate (5 block topics, %d blocks each): %d lost, %s MB' % (
        ra['factor_achieved'], ra['published_per_topic'], ra['lost'], ra['bag_mb']))
    mc = result['message_cost']
    print('message cost (%d float64 per message, %g Hz, EventsExecutor sink): publish %s us, receive %s us '
          'of CPU per message' % (mc['values_per_message'], mc['rate_hz'], mc['publish_us'], mc['receive_us']))
    return 0


if __name__ == '__main__' and sys.argv[1:2] == ['--message-sink']:
    _message_sink(int(sys.argv[2]))
