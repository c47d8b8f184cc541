"""Own process launcher of the bench suite (``gear-bench up``), launch_ros in spirit.

Every node runs as a separate process ``python -m gear_bench.nodes.<node>
--ros-args --params-file <config>/bench.yaml -r __ns:=<ns> -p <override>...``,
its output in ``<log_dir>/<node>.log``. A small rclpy node in this process
(:class:`Sequencer`) follows bench time (``/clock`` in lockstep, else wall
time since the plant's block 0, from the ``drive/block`` labels), logs the scenario's operating points,
optionally publishes them as topic setpoints, and ends the run after
``duration_s`` of bench time. Stopping: SIGINT to one node at a time, the
last started first, then SIGTERM and SIGKILL after timeouts; the recorder is
stopped last so nothing is lost.

Example::

    with Bench(scenario='paper', duration_s=3, record='run1') as bench:
        bench.wait()
"""
import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray

import gear_bench
from gear_bench.node_support.common import TEARDOWN_DEADLINE_S, TEARDOWN_DEADLINE_SIGNAL, SideNode
from gear_bench.bags import recording
from gear_bench.nodes.analyzer import PLOT_METRICS
from gear_bench.nodes import SUITE     # the bench nodes in start order (gear_pair last: it gates its start)
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS
from gear_model import effects
from gear_model.bench import blocks
from gear_model.bench.actuators import (PLC_IO_DELAY_SCANS, BrakeParameters, MagneticPowderBrake, ServoDrive,
                                        ServoDriveParameters, load_scenario)
from gear_model.physics.parameters import ParameterError

#: nodes that take the scenario file as a program (docs/nodes.md "Setpoint sources")
PROGRAM_NODES = ('gear_pair', 'servo_drive', 'brake')
#: measured block topic (relative to the namespace) each node publishes
BLOCK_TOPICS = {'servo_drive': 'drive/block', 'brake': 'brake/block', 'encoders': 'daq/encoders',
                'torque_meters': 'daq/torque', 'accelerometer': 'daq/accel'}
#: where the drive's and the brake's setpoints come from (Bench, `gear-bench up --setpoints`)
SETPOINT_MODES = ('program', 'topic', 'external')
#: setpoint topics the sequencer publishes in ``setpoints='topic'`` mode: drive [rpm], brake [N m]
SETPOINT_TOPICS = ('drive/setpoint_rpm', 'brake/setpoint_nm')
#: 50 Hz typed topic (relative to the namespace) of each sensor node: one message per 2 blocks
TYPED_TOPICS = {'encoders': ('joint_states',), 'torque_meters': ('input_wrench', 'output_wrench'),
                'accelerometer': ('imu',)}
#: blocks per typed-topic message (50 Hz against 100 blocks/s)
BLOCKS_PER_TYPED_MESSAGE = 2
#: every measured topic (relative to the namespace) each node publishes: the recorder must have
#: subscribed to all of them before gear_pair starts (gear_pair/status: a start_subscribers gate)
MEASURED_TOPICS = {
    'servo_drive': ('drive/block', 'drive/status'), 'brake': ('brake/block', 'brake/status'),
    'encoders': ('daq/encoders', 'joint_states'),
    'torque_meters': ('daq/torque', 'input_wrench', 'output_wrench'),
    'accelerometer': ('daq/accel', 'imu'),
    'analyzer': ('analysis/dte', 'analysis/metrics', 'analysis/dte_spectrum', 'analysis/accel_spectrum')
    + tuple('analysis/' + m for m in PLOT_METRICS)}
#: viewers `up` may start besides the suite (read-only unless allow_control; docs/dashboard.md)
VIEWERS = ('dashboard', 'foxglove_bridge')
PR_SET_PDEATHSIG = 1
#: wall time [s] the launcher waits at the end of a run for the predictor to catch up
PREDICTOR_DRAIN_TIMEOUT_S = 20.0
#: wall time [s] the launcher waits at the end of a run for the recorder to have every block
DRAIN_TIMEOUT_S = 10.0
#: wall time [s] between the end of the run and the stop, for in-flight messages
DRAIN_S = 0.5
#: before the first node starts, look this long [s, wall] for another bench already publishing on
#: the namespace (DDS discovery on localhost takes 0.1-3 s; one found later is caught by every check())
OTHER_BENCH_DISCOVERY_S = 1.5
#: block topics whose publishers identify a running bench: (topic, node of this suite publishing it)
BENCH_IDENTITY_TOPICS = (('truth/plant', 'gear_pair'), ('daq/encoders', 'encoders'),
                         ('drive/block', 'servo_drive'))


class BenchError(RuntimeError):
    """The suite could not start, a node failed, or a stop was not clean."""


def config_dir():
    """config/ next to the imported gear_bench (source tree), else <sys.prefix>/share/gear_bench/config."""
    repo = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(gear_bench.__file__))), 'config')
    share = os.path.join(sys.prefix, 'share', 'gear_bench', 'config')
    for d in (repo, share):
        if os.path.isfile(os.path.join(d, 'bench.yaml')):
            return d
    raise BenchError('config/bench.yaml found neither in %s nor in %s; run scripts/setup.sh' % (repo, share))


def scenario_path(name):
    """Path of scenario ``name`` (a file path, or a name in <config>/scenarios/)."""
    if os.path.isfile(name):
        return os.path.abspath(name)
    d = os.path.join(config_dir(), 'scenarios')
    path = os.path.join(d, name if name.endswith('.yaml') else name + '.yaml')
    if not os.path.isfile(path):
        have = sorted(f[:-5] for f in os.listdir(d) if f.endswith('.yaml')) if os.path.isdir(d) else []
        raise BenchError('scenario %r not found: no %s; available: %s' % (name, path, ', '.join(have) or 'none'))
    return path


def parse_speed_up(value):
    """``None`` = real time; a float > 0 = lockstep at that factor; 'max' or 0 = as fast as possible."""
    if value is None:
        return None
    if str(value).lower() == 'max':
        return 0.0
    try:
        x = float(value)
    except ValueError:
        raise BenchError("--speed-up %r: give a number > 0, or 'max' / 0 for as fast as possible" % value) from None
    if not x >= 0 or x == float('inf'):
        raise BenchError("--speed-up %r: give a number > 0, or 'max' / 0 for as fast as possible" % value)
    return x


def start_gates(nodes, recorder=False, with_truth=False, predictor=False, clock_subscribers=0):
    """gear_pair's ``start_subscribers`` for a suite of ``nodes``: every block node on truth/plant
    (and the recorder with truth), the recorder on gear_pair/status, and the analyzer (plus the
    recorder, and the predictor on daq/torque) on the sensor topics, so that no consumer of the
    measured blocks misses block 0 (a lockstep run must not depend on start-up timing).

    In lockstep, ``clock_subscribers`` is every process on bench time (gear_pair's own time source
    and the launcher's sequencer among them): ``/clock`` waits for them all, or the sequencer's
    setpoints start whenever its discovery of gear_pair happens to end (a loaded machine: 1.35 s
    of bench time late, and the pinion still below its speed at the end of a 2.5 s run)."""
    gates = ['truth/plant=%d' % (with_truth + sum(n in BLOCK_TOPICS for n in nodes))]
    gates += ['/clock=%d' % clock_subscribers] if clock_subscribers else []
    gates += ['gear_pair/status=1'] if recorder else []
    if 'analyzer' in nodes:
        for node in ('encoders', 'accelerometer', 'torque_meters'):
            if node in nodes:
                topic = BLOCK_TOPICS[node]
                gates.append('%s=%d' % (topic, 1 + recorder + (predictor and topic == 'daq/torque')))
    return gates


def _ros_value(v):
    """Value as written after ``-p name:=``."""
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (list, tuple)):
        return '[' + ','.join(_ros_value(x) if not isinstance(x, str) else "'%s'" % x for x in v) + ']'
    return str(v)


def _die_with_parent():
    """In the child: SIGTERM (a clean stop) when the launcher dies, even by SIGKILL (Linux prctl)."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class Sequencer:
    """rclpy node (own context, own thread) following bench time through the scenario.

    Real time: a wall-time timer every ``period_s``, bench time from the first drive block's
    label. Lockstep: each ``/clock`` message, publishing once ``period_s`` of bench time has
    passed since the last setpoint. A sim-time timer fires once however many periods it missed:
    with the plant as fast as possible on a loaded machine it gave 6-9 setpoints in 2.5 s of bench
    time, and the drive's 1 s setpoint watchdog ramped the pinion down (430 rpm for 600).
    """

    def __init__(self, namespace, scenario, duration_s, lockstep, publish_setpoints, block_period_ns,
                 period_s=0.1, predictor_namespace=None, follow_program=True):
        self.scenario, self.duration_s, self.lockstep = scenario, duration_s, lockstep
        self.follow_program = follow_program
        self.period_s = period_s
        self.done = threading.Event()
        self.predictor_status = {}      # key -> value of the predictor's newest gear_pair/status
        self.bench_time_s = None
        self.step = None
        self.publisher_counts = {}      # identity topic -> publishers seen at the last count
        self._block_period_ns = block_period_ns
        self._plant_start_ns = None
        self._next_setpoint_s = 0.0     # lockstep: bench time of the next setpoint [s]
        # its timer on wall time in both modes (publisher counts; real time: the setpoints)
        self._side = SideNode('sequencer', namespace)
        self.node = self._side.node      # EventsExecutor: it takes every /clock, the cheap executor
        self._pubs = None
        if publish_setpoints:
            self._pubs = tuple(self.node.create_publisher(Float64, t, DEFAULT_QOS) for t in SETPOINT_TOPICS)
        # real time: bench time from the first drive block's label (then unsubscribed); lockstep: /clock
        self._block_sub = None if lockstep else self.node.create_subscription(
            Float64MultiArray, 'drive/block', self._on_block, BLOCK_QOS)
        if lockstep:
            self.node.create_subscription(Clock, '/clock', self._on_clock, DEFAULT_QOS)
        if predictor_namespace:
            self.node.create_subscription(DiagnosticArray, predictor_namespace + '/gear_pair/status',
                                          self._on_predictor_status, DEFAULT_QOS)
        self.node.create_timer(period_s, self._on_timer)
        self._side.start()

    def _on_block(self, msg):
        if self._plant_start_ns is None:   # real time: block k starts at wall time start + k * period
            t0_ns, _, seq = blocks.parse_sample_label(msg.layout.dim[0].label)
            self._plant_start_ns = t0_ns - seq * self._block_period_ns

    def _on_predictor_status(self, msg):
        self.predictor_status = {kv.key: kv.value for kv in msg.status[0].values}

    def count_publishers(self):
        """{identity topic: number of publishers} on the bench namespace now."""
        ns = self.node.get_namespace().rstrip('/')
        return {t: self.node.count_publishers(ns + '/' + t) for t, _ in BENCH_IDENTITY_TOPICS}

    def start_program(self):
        """Publish the setpoints of bench time 0 before block 0 (the plant is not started yet), so
        that the drive and the brake have them from the first block. Left to the first ``/clock``,
        they came 0.5-0.7 s of bench time late at full speed-up: the first publish and log of the
        sequencer took 0.14 s of wall time while the plant ran on."""
        self._next_setpoint_s = self.period_s
        self._follow(0.0)

    def setpoint_subscribers(self):
        """Subscriptions matched with each setpoint publisher (drive, brake); () without them."""
        return () if self._pubs is None else tuple(pub.get_subscription_count() for pub in self._pubs)

    def _on_clock(self, msg):
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        if t >= self._next_setpoint_s:
            self._next_setpoint_s = t + self.period_s - 1e-9
            self._follow(t)
        self._reached(t)

    def _on_timer(self):
        self.publisher_counts = self.count_publishers()
        if self.lockstep or self._plant_start_ns is None:
            return
        if self._block_sub is not None:     # the start is known: stop taking 100 blocks/s
            self.node.destroy_subscription(self._block_sub)
            self._block_sub = None
        t = (time.time_ns() - self._plant_start_ns) * 1e-9
        self._follow(t)
        self._reached(t)

    def _follow(self, t):
        """The program at bench time ``t`` [s]: log a new step, publish the setpoints."""
        op = self.scenario.setpoint_at(t) if self.follow_program else None
        if self.follow_program and op is not self.step:
            self.step = op
            self.node.get_logger().info(
                'bench time %.2f s: %s' % (t, 'program ended' if op is None else '%g rpm, %g N m input torque'
                                           % (op.pinion_speed_rpm, op.input_torque_nm)))
        if self._pubs is not None:
            rpm, load = (0.0, 0.0) if op is None else (self.scenario.speed_at(t),
                                                       op.input_torque_nm * self.scenario.gear_ratio)
            self._pubs[0].publish(Float64(data=float(rpm)))
            self._pubs[1].publish(Float64(data=float(load)))

    def _reached(self, t):
        self.bench_time_s = t
        if self.duration_s is not None and t >= self.duration_s:
            self.done.set()

    def close(self):
        self._side.close()


class Bench:
    """The bench suite as separate processes; a context manager.

    Parameters
    ----------
    scenario : str
        Scenario name in config/scenarios/ or a path.
    duration_s : float, optional
        Bench time [s] after which :meth:`wait` returns; default the scenario's
        total duration; ``float('inf')`` runs until interrupted.
    record : str, optional
        Bag directory: run the recorder too.
    speed_up : None, float or 'max'
        None = real time; X = /clock lockstep at X times real time (0 or 'max' = as fast as possible).
    with_truth : bool
        Record ``<ns>/truth/**`` too (marked as truth in the bag).
    namespace : str
        Bench namespace.
    nodes : sequence of str, optional
        Subset of :data:`SUITE` to run (default all).
    overrides : dict, optional
        ``{node: {parameter: value}}`` added after the params file.
    setpoints : 'program', 'topic' or 'external'
        'program': drive, brake and plant run the scenario as their program
        (deterministic in lockstep); 'topic': the sequencer publishes the
        setpoints on ``drive/setpoint_rpm`` and ``brake/setpoint_nm`` every 0.1 s;
        'external': drive and brake follow only their setpoint topics, from any
        node (a user's controller, ``ros2 topic pub``), nothing of the launcher
        publishes them, and the run lasts until interrupted unless ``duration_s``
        is given (the scenario still chooses the plant: its pair and hidden effects).
    storage : 'mcap' or 'sqlite3'
        Bag storage.
    log_dir : str, optional
        Where the ``<node>.log`` files go (default a new temporary directory).
    predictor : str, optional
        Model YAML: also run ``gear_pair`` in predictor mode in ``<namespace>_predictor``
        (process name ``predictor``), fed with the measured torques; the analyzer then
        publishes residual metrics against its ``predicted`` topic.
    """

    def __init__(self, scenario='paper', duration_s=None, record=None, speed_up=None, with_truth=False,
                 namespace='/bench', nodes=None, overrides=None, setpoints='program', storage='mcap',
                 log_dir=None, stop_timeout_s=10.0, predictor=None, effects_dirs=(), viewers=None):
        if not namespace.startswith('/'):
            raise BenchError('namespace %r: must start with / (e.g. /bench)' % namespace)
        if setpoints not in SETPOINT_MODES:
            raise BenchError("setpoints %r: use one of %s" % (setpoints, ', '.join(map(repr, SETPOINT_MODES))))
        if duration_s is not None and not duration_s > 0:
            raise BenchError('duration %r s: must be > 0' % duration_s)
        if with_truth and not record:
            raise BenchError('--with-truth needs --record BAG')
        unknown = sorted(set(nodes or ()) - set(SUITE))
        if unknown:
            raise BenchError('node %r is not in the suite %s' % (unknown[0], ', '.join(SUITE)))
        self.config_dir = config_dir()
        self.params_file = os.path.join(self.config_dir, 'bench.yaml')
        unknown = sorted(set(viewers or {}) - set(VIEWERS))
        if unknown:
            raise BenchError('viewer %r: one of %s' % (unknown[0], ', '.join(VIEWERS)))
        self.viewers = {name: dict(params) for name, params in (viewers or {}).items()}
        self.effects_dirs = tuple(os.path.abspath(d) for d in effects_dirs)
        for directory in self.effects_dirs:      # here too: the program check builds the plant
            try:
                effects.load_dir(directory)
            except ParameterError as exc:
                raise BenchError('--effects-dir: %s' % exc) from None
        self.scenario_path = scenario_path(scenario)
        self.scenario = load_scenario(self.scenario_path)
        if duration_s is None:
            duration_s = float('inf') if setpoints == 'external' else self.scenario.total_duration_s
        self.duration_s = duration_s
        self.record = os.path.abspath(record) if record else None
        if self.record and os.path.exists(self.record):
            raise BenchError('--record %s exists already; choose a new bag directory' % self.record)
        self.speed_up = parse_speed_up(speed_up)
        self.lockstep = self.speed_up is not None
        self.with_truth = with_truth
        self.namespace = namespace.rstrip('/') or '/'
        self.nodes = [n for n in SUITE if nodes is None or n in nodes]
        if predictor is not None and not os.path.isfile(predictor):
            raise BenchError('--predictor %s: no such model YAML file' % predictor)
        self.predictor = os.path.abspath(predictor) if predictor else None
        self.predictor_namespace = self.namespace.rstrip('/') + '_predictor'
        self.overrides = overrides or {}
        self.setpoints = setpoints
        self.storage = storage
        self.log_dir = log_dir or tempfile.mkdtemp(prefix='gear_bench_run_')
        os.makedirs(self.log_dir, exist_ok=True)
        self.stop_timeout_s = stop_timeout_s
        self._check_program()
        self.processes = {}
        self.sequencer = None
        self.returncodes = None

    # -- process handling -------------------------------------------------
    def _env(self):
        env = dict(os.environ)
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        root = os.path.dirname(os.path.dirname(os.path.abspath(gear_bench.__file__)))
        env['PYTHONPATH'] = root + (os.pathsep + env['PYTHONPATH'] if env.get('PYTHONPATH') else '')
        env['PYTHONUNBUFFERED'] = '1'
        return env

    def node_parameters(self, node):
        """Per-run parameter overrides of ``node`` (after the params file)."""
        p = {}
        if self.lockstep:
            p['use_sim_time'] = True
        if node == 'gear_pair':
            if self.lockstep:
                p['speed_up'] = self.speed_up
            if self.duration_s != float('inf'):
                p['duration_s'] = float(self.duration_s)
            on_bench_time = len(self.nodes) + bool(self.record) + bool(self.predictor) + len(self.viewers) + 1
            p['start_subscribers'] = start_gates(self.nodes, bool(self.record), self.with_truth,
                                                 bool(self.predictor), on_bench_time if self.lockstep else 0)
        if node in PROGRAM_NODES and (node == 'gear_pair' or self.setpoints == 'program'):
            p['scenario'] = self.scenario_path
        if node == 'recorder':
            p.update(bag_path=self.record, record_truth=self.with_truth, storage=self.storage)
        if node == 'predictor':
            p.update(mode='predictor', model=self.predictor, measured_namespace=self.namespace)
        if node in ('gear_pair', 'predictor') and self.effects_dirs:
            p['effects_dirs'] = os.pathsep.join(self.effects_dirs)
        if node == 'analyzer' and self.predictor:
            p['predictor_namespace'] = self.predictor_namespace
        if node in self.viewers:
            p.update(self.viewers[node])
            if node == 'dashboard' and self.predictor:
                p['predictor_namespace'] = self.predictor_namespace
        p.update(self.overrides.get(node, {}))
        return p

    def command(self, node):
        """argv of ``node``'s process."""
        module, ns = ('gear_pair', self.predictor_namespace) if node == 'predictor' else (node, self.namespace)
        args = [sys.executable, '-m', 'gear_bench.nodes.' + module, '--ros-args',
                '--params-file', self.params_file, '-r', '__ns:=' + ns]
        for k, v in self.node_parameters(node).items():
            args += ['-p', '%s:=%s' % (k, _ros_value(v))]
        return args

    def _spawn(self, node):
        log = open(os.path.join(self.log_dir, node + '.log'), 'w')
        # own session: a terminal Ctrl-C reaches the launcher only, which stops the nodes in order
        proc = subprocess.Popen(self.command(node), env=self._env(), stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=_die_with_parent)
        log.close()
        self.processes[node] = proc

    def log_tail(self, node, lines=8):
        """Last lines of ``node``'s log."""
        try:
            with open(os.path.join(self.log_dir, node + '.log'), errors='replace') as f:
                return ''.join(f.readlines()[-lines:])
        except OSError:
            return ''

    def check(self):
        """Raise BenchError if a node has exited or another bench publishes on the namespace."""
        if self.sequencer is not None:
            text = self._second_bench(self.sequencer.publisher_counts, self._own_publishers())
            if text:
                raise BenchError(text + ('; the bag %s may hold its blocks: delete it' % self.record
                                         if self.record and 'recorder' in self.processes else ''))
        for node, proc in self.processes.items():
            code = proc.poll()
            if code is not None:
                how = ' (killed by %s)' % signal.Signals(-code).name if code < 0 else ''
                raise BenchError('node %s exited with code %s%s while the bench was running: the bench was '
                                 'stopped; last log lines (%s):\n%s' % (
                                     node, code, how, os.path.join(self.log_dir, node + '.log'),
                                     self.log_tail(node)))

    # -- lifecycle --------------------------------------------------------
    def start(self):
        """Start the recorder (if recording), the nodes, the sequencer, and gear_pair once the
        recorder has subscribed to every measured topic and the predictor (if any) is matched with
        the measured torque blocks."""
        try:
            self.sequencer = Sequencer(self.namespace, self.scenario, self.duration_s, self.lockstep,
                                       self.setpoints == 'topic', self._block_period_ns(),
                                       predictor_namespace=self.predictor_namespace if self.predictor else None,
                                       follow_program=self.setpoints != 'external')
            self._refuse_second_bench()
            if self.record:
                self._spawn('recorder')
                self._wait_until(lambda: recording.read_sidecar(self.record) is not None, 'recorder started')
            for node in self.nodes + (['predictor'] if self.predictor else []) + list(self.viewers):
                if node != 'gear_pair':
                    self._spawn(node)
            if self.record:   # the sequencer's setpoint topics are measured topics too
                want = {self.namespace.rstrip('/') + '/' + t for n in self.nodes for t in MEASURED_TOPICS.get(n, ())}
                if self.setpoints == 'topic':
                    want |= {self.namespace.rstrip('/') + '/' + t for t in SETPOINT_TOPICS}
                self._wait_until(lambda: want <= set(recording.read_sidecar(self.record).get('topics') or {}),
                                 'recorder subscribed to ' + ', '.join(sorted(want)))
            if self.setpoints == 'topic':
                self._wait_until(self._setpoints_matched, 'the setpoint topics (%s) matched with the drive, '
                                 'the brake and the recorder' % ', '.join(SETPOINT_TOPICS))
            if self.predictor:   # its daq/torque subscription must be matched before block 0
                self._wait_until(lambda: int(self.sequencer.predictor_status.get('measured_publishers', 0)) >= 1,
                                 'predictor matched with %s/daq/torque' % self.namespace.rstrip('/'))
            if self.setpoints != 'external':
                self.sequencer.start_program()
            if 'gear_pair' in self.nodes:
                self._spawn('gear_pair')
        except BaseException:
            self.stop()
            raise
        return self

    def _setpoints_matched(self):
        """True once the sequencer's setpoint publishers have matched the drive's and the brake's
        subscriptions (and the recorder's): a volatile setpoint sent before the match is lost (on a
        loaded machine the drive got its first one 1.3 s of bench time late)."""
        want = [int(node in self.nodes) + bool(self.record) for node in ('servo_drive', 'brake')]
        return all(have >= n for have, n in zip(self.sequencer.setpoint_subscribers(), want))

    def _second_bench(self, counts, own):
        """BenchError text if ``counts`` shows publishers beyond this bench's ``own`` ones, else None."""
        extra = {t: n - own.get(t, 0) for t, n in counts.items() if n > own.get(t, 0)}
        if not extra:
            return None
        ns = self.namespace.rstrip('/')
        return ('another bench is publishing on %s in ROS_DOMAIN_ID=%s (%s): stop it, or run this bench in '
                'its own namespace (--namespace %s2) or ROS domain (ROS_DOMAIN_ID=<another number>)' % (
                    self.namespace, os.environ.get('ROS_DOMAIN_ID', '0'),
                    ', '.join('%d more publisher(s) of %s/%s' % (n, ns, t) for t, n in sorted(extra.items())), ns))

    def _own_publishers(self):
        """Publishers of the identity topics among this bench's started nodes."""
        return {t: int(node in self.processes) for t, node in BENCH_IDENTITY_TOPICS}

    def _refuse_second_bench(self):
        """BenchError if another bench already publishes on the namespace (looked for for a while)."""
        deadline = time.monotonic() + OTHER_BENCH_DISCOVERY_S
        while True:
            text = self._second_bench(self.sequencer.count_publishers(), {})
            if text:
                raise BenchError(text)
            if time.monotonic() > deadline:
                return
            time.sleep(0.1)

    def _file_parameters(self, node):
        """``node``'s parameters from the params file with this run's overrides."""
        with open(self.params_file) as f:
            tree = yaml.safe_load(f) or {}
        params = dict((tree.get('/**/' + node) or {}).get('ros__parameters') or {})
        params.update(self.overrides.get(node, {}))
        return params

    def _block_period_ns(self):
        """Plant block period [ns] from the params file and overrides."""
        gp = self._file_parameters('gear_pair')
        return int(gp.get('block_samples', 500)) * 10**9 // int(gp.get('sample_rate_hz', 50_000))

    def _check_program(self):
        """BenchError, before any node starts, for a program step the drive's or the brake's interlocks
        would refuse or the plant model cannot run (a real contact ratio >= 2)."""
        where = 'scenario %s' % self.scenario_path
        try:
            drive = ServoDrive(ServoDriveParameters.from_mapping(self._file_parameters('servo_drive')))
            brake = MagneticPowderBrake(BrakeParameters.from_mapping(self._file_parameters('brake')))
            plant = self.scenario.plant_model()
        except ParameterError as exc:
            raise BenchError('%s: %s (parameters from %s)' % (where, exc, self.params_file)) from None
        for i, op in enumerate(self.scenario.operating_points):
            step = '%s operating_points[%d] (%g rpm, %g N m)' % (where, i, op.pinion_speed_rpm, op.input_torque_nm)
            speeds = (op.pinion_speed_rpm,) + ((op.end_speed_rpm,) if op.is_sweep else ())
            for rpm in speeds:           # a sweep: both of its ends
                ok, reason = drive.request_setpoint(rpm, None)
                if ok:
                    ok, reason = brake.request_torque(op.input_torque_nm * self.scenario.gear_ratio)
                if not ok:
                    raise BenchError('%s: the bench would refuse it at %g rpm: %s; change the step or the '
                                     'interlock parameters in %s' % (step, rpm, reason, self.params_file))
                try:
                    plant.build_spec(op.input_torque_nm, rpm)
                except ParameterError as exc:
                    raise BenchError('%s: the plant model cannot run it at %g rpm: %s' % (step, rpm, exc)) from None

    def _wait_until(self, condition, what, timeout_s=60.0):
        """Poll ``condition`` every 0.1 s; BenchError naming ``what`` on timeout or a node exit."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            self.check()
            if time.monotonic() > deadline:
                raise BenchError('timed out after %g s waiting for: %s; logs in %s' % (timeout_s, what, self.log_dir))
            time.sleep(0.1)

    @property
    def predicted_blocks(self):
        """Blocks the predictor reported as predicted on its status (None without a predictor)."""
        if not self.predictor or self.sequencer is None:
            return None
        return int(self.sequencer.predictor_status.get('blocks', 0))

    def _predictor_processed(self):
        """Measured blocks the predictor has processed (predicted or rejected), from its status."""
        status = self.sequencer.predictor_status
        return int(status.get('blocks', 0)) + int(status.get('rejected_blocks', 0))

    @property
    def bench_time_s(self):
        """Bench time the sequencer last saw [s] (None before the plant started)."""
        return self.sequencer.bench_time_s if self.sequencer else None

    def wait(self, timeout_s=None, start_timeout_s=120.0):
        """Block until ``duration_s`` of bench time has passed; BenchError if a node fails.

        ``timeout_s`` bounds the wall time [s] (None = no bound); ``start_timeout_s`` [s, wall]
        bounds the wait for the plant's first block (needs gear_pair in the suite).
        """
        now = time.monotonic()
        deadline = None if timeout_s is None else now + timeout_s
        start_deadline = now + start_timeout_s if 'gear_pair' in self.nodes else None
        while not self.sequencer.done.wait(0.2):
            self.check()
            now = time.monotonic()
            late_start = start_deadline is not None and self.bench_time_s is None and now > start_deadline
            if late_start or (deadline is not None and now > deadline):
                where = ('the plant never started (no %s seen)' % ('/clock' if self.lockstep else 'drive/block')
                         if self.bench_time_s is None else 'bench time reached only %.2f s' % self.bench_time_s)
                raise BenchError('%s after %g s wall time (run: %g s of bench time); node logs in %s%s' % (
                    where, start_timeout_s if late_start else timeout_s, self.duration_s, self.log_dir,
                    '; gear_pair log:\n' + self.log_tail('gear_pair', 3) if 'gear_pair' in self.processes else ''))
        self.check()
        if self.predictor and self.duration_s != float('inf'):   # it processes a backlog after the plant
            n_blocks = int(round(self.duration_s * 1e9 / self._block_period_ns()))
            deadline = time.monotonic() + PREDICTOR_DRAIN_TIMEOUT_S
            while self._predictor_processed() < n_blocks and time.monotonic() < deadline:
                self.check()
                time.sleep(0.1)
        if self.record and 'gear_pair' in self.nodes and self.duration_s != float('inf'):
            self._wait_recorded(int(round(self.duration_s * 1e9 / self._block_period_ns())))
        time.sleep(DRAIN_S)

    def _wait_recorded(self, n_blocks):
        """Wait (at most DRAIN_TIMEOUT_S) until the recorder's sidecar counts ``n_blocks`` on every
        measured block topic and ``n_blocks / 2`` on every 50 Hz typed topic: a node stopped
        earlier takes its undelivered messages with it."""
        ns = self.namespace.rstrip('/') + '/'
        expected = {ns + BLOCK_TOPICS[n]: n_blocks for n in self.nodes if n in BLOCK_TOPICS}
        expected.update({ns + t: n_blocks // BLOCKS_PER_TYPED_MESSAGE
                         for n in self.nodes for t in TYPED_TOPICS.get(n, ())})
        deadline = time.monotonic() + DRAIN_TIMEOUT_S
        while time.monotonic() < deadline:
            counts = self.recorder_counts()
            if all((counts.get(t) or {}).get('received', 0) >= n for t, n in expected.items()):
                return
            self.check()
            time.sleep(0.1)

    def _stop_procs(self, names):
        """Stop ``names`` one at a time, the last started first; return {name: code}.

        Each gets SIGINT and up to ``stop_timeout_s`` to exit before the next is
        signalled, so no two nodes tear their DDS entities down at once (Fast
        DDS was seen to block for good in a teardown concurrent with its peers';
        docs/reliability.md). Any still running then gets SIGTERM, then SIGUSR1
        (its stacks into its log) and SIGKILL.
        """
        live = []
        for n in reversed(names):
            proc = self.processes[n]
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(self.stop_timeout_s)
                except subprocess.TimeoutExpired:
                    live.append(n)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if not live:
                break
            if sig == signal.SIGKILL:      # a node that ignores both: its stacks into its log first
                for n in live:
                    self.processes[n].send_signal(signal.SIGUSR1)
                time.sleep(0.5)
            for n in live:
                self.processes[n].send_signal(sig)
            deadline = time.monotonic() + 5.0
            for n in live:
                try:
                    self.processes[n].wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            live = [n for n in live if self.processes[n].poll() is None]
        return {n: self.processes[n].poll() for n in names}

    def stop(self):
        """Stop everything (recorder last); return {node: exit code}. Idempotent."""
        if self.returncodes is not None:
            return self.returncodes
        if self.sequencer is not None:
            self.sequencer.close()
        codes = self._stop_procs([n for n in self.processes if n != 'recorder'])
        if 'recorder' in self.processes:
            codes.update(self._stop_procs(['recorder']))
        self.returncodes = codes
        return codes

    def failures(self):
        """Human-readable list of nodes that did not stop cleanly (exit code != 0).

        A node ended by its teardown deadline (``-TEARDOWN_DEADLINE_SIGNAL``,
        after it had flushed everything) is not a failure: see
        :meth:`teardown_deadlines`.
        """
        out = []
        for n, c in (self.returncodes or {}).items():
            if c != 0 and c != -TEARDOWN_DEADLINE_SIGNAL:
                hint = ' (killed: run `gear-bench bag-recover %s`)' % self.record if n == 'recorder' and c < 0 else ''
                out.append('%s exited with code %s%s; log %s' % (n, c, hint, os.path.join(self.log_dir, n + '.log')))
        return out

    def teardown_deadlines(self):
        """Warnings for the nodes whose rclpy teardown passed its deadline (stacks in their logs)."""
        return ['%s: its rclpy teardown (Fast DDS) did not return within %d s after everything was flushed, '
                'so it was ended (SIGALRM); stacks in %s' % (n, TEARDOWN_DEADLINE_S, os.path.join(self.log_dir, n + '.log'))
                for n, c in (self.returncodes or {}).items() if c == -TEARDOWN_DEADLINE_SIGNAL]

    def recording_problems(self):
        """Blocks the recorder missed (seq gaps, or a measured topic not recorded from its first block)."""
        counts = self.recorder_counts()
        out = ['%s: %d missing blocks' % (t, c['missing_blocks']) for t, c in sorted(counts.items())
               if c.get('missing_blocks')]
        ns = self.namespace.rstrip('/')
        for n in self.nodes:
            if n in BLOCK_TOPICS and self.record:
                topic = ns + '/' + BLOCK_TOPICS[n]
                # commands start at the block the PLC's first output reaches
                first = PLC_IO_DELAY_SCANS if n in ('servo_drive', 'brake') else 0
                got = (counts.get(topic) or {}).get('first_seq')
                if got is None or got > first:
                    out.append('%s: first recorded block %s, expected %d' % (topic, got, first))
        return out

    def recorder_counts(self):
        """Recorder's per-topic counts from the bag's sidecar (after stop)."""
        side = recording.read_sidecar(self.record) if self.record else None
        return (side or {}).get('topics', {})

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False
