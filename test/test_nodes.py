"""Bench nodes in real processes over DDS: topic outputs, lockstep, interlocks, parameters, shutdown.

One lockstep run (speed_up 0) of the whole suite on a short paper scenario
(600 rpm, 5 then 10 N m) feeds most tests; a second lockstep run at speed_up 1
checks that the data do not depend on the speed-up; a small run checks the
drive interlocks; bad parameters are checked by starting each node once.
Only measured topics are used for the physics checks; truth/plant is used to
check the protocol (sensor timing, offline replay).
"""
import math
import os
import signal as os_signal
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest
import rclpy
from scipy import signal
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray

from gear_bench.node_support.common import (EXIT_PARAMETER_ERROR, TEARDOWN_DEADLINE_S, TEARDOWN_DEADLINE_SIGNAL, BenchNode,
                                    SideNode)
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, block_to_msg, msg_to_block
from gear_bench.nodes.gear_pair import STARTUP_BLOCKS
from gear_model.bench.actuators import PLC_IO_DELAY_SCANS, BrakeParameters, load_scenario, speed_reference_rad_s
from gear_model.bench.bench_plant import BenchPlant
from gear_model.physics.dynamics import CHANNELS
from gear_model.physics.geometry import GearGeometry
from gear_model.physics.model import GearPairModel
from gear_model.bench.sensors import AccelerometerModel, EncoderModel, TorqueMeterModel
from gear_model.physics.parameters import node_parameters
from processes import stop

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH_YAML = os.path.join(REPO, 'config', 'bench.yaml')
PAPER_MODEL = os.path.join(REPO, 'config', 'models', 'paper.yaml')
FS = 50_000
BLOCK_S = 0.01
STEP_S = 3.0            # first operating point lasts this long, then 10 N m
RUN_S = 5.5
BLOCK_TOPICS = ('truth/plant', 'daq/encoders', 'daq/torque', 'daq/accel', 'drive/block', 'brake/block',
                '/predictor/predicted')
SENSORS = ('encoders', 'torque_meters', 'accelerometer')
SENSOR_TOPICS = {'encoders': ('daq/encoders', 'joint_states'),
                 'torque_meters': ('daq/torque', 'input_wrench', 'output_wrench'),
                 'accelerometer': ('daq/accel', 'imu')}


# ----------------------------------------------------------------------------- helpers

def node_cmd(node, params=(), namespace='/bench', params_file=BENCH_YAML):
    cmd = [sys.executable, '-m', 'gear_bench.nodes.' + node, '--ros-args', '--params-file', params_file,
           '-r', '__ns:=' + namespace]
    for p in params:
        cmd += ['-p', p]
    return cmd


class Procs:
    """Node processes with their logs."""

    def __init__(self, log_dir):
        self.log_dir = log_dir
        self.procs = {}

    def start(self, name, node, params=(), namespace='/bench'):
        log = open(os.path.join(self.log_dir, name + '.log'), 'w')
        self.procs[name] = subprocess.Popen(node_cmd(node, params, namespace), cwd=REPO, stdout=log,
                                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        log.close()

    def log(self, name):
        with open(os.path.join(self.log_dir, name + '.log'), errors='replace') as f:
            return f.read()

    def stop(self, sig_for=lambda name: os_signal.SIGINT, timeout_s=30.0):
        """Signal the processes one at a time, the last started first; return {name: (exit code, log)}.

        Like ``gear-bench up`` (one node's teardown at a time). A process
        still running ``timeout_s`` after its signal is 'hung': it is sent
        SIGUSR1 first (run_node's faulthandler prints every thread's stack
        into its log, which the failure shows), then killed.
        """
        result = {}
        for name in reversed(list(self.procs)):
            code, _, _ = stop(self.procs[name], sig_for(name), timeout_s)
            result[name] = (code, self.log(name))
        return result


def exited_cleanly(name, code, log, expected=0):
    """True for exit code ``expected`` (0: a clean stop; EXIT_PARAMETER_ERROR: refused parameters);
    also for a node ended by its rclpy teardown deadline, with a warning.

    That deadline (node_common.TEARDOWN_DEADLINE_S) ends a node whose Fast DDS
    teardown blocked after ``close()`` had flushed everything (or after a
    refused parameter had been reported); its log holds the stacks, which must
    show the teardown. The warning shows in pytest's summary, so each
    occurrence is counted (docs/reliability.md).
    """
    if code == -TEARDOWN_DEADLINE_SIGNAL and 'in _teardown' in log:
        warnings.warn('%s: rclpy teardown passed its deadline (stacks: %s)' % (
            name, ' | '.join(l.strip() for l in log.splitlines() if l.strip().startswith('File'))[:600]))
        return True
    return code == expected


class Collector:
    """Test-side rclpy node collecting every bench topic."""

    def __init__(self, context, namespace='/bench'):
        self.node = BenchNode('test_collector', namespace=namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.blocks = {t: [] for t in BLOCK_TOPICS}
        self.typed = {t: [] for t in ('joint_states', 'input_wrench', 'output_wrench', 'imu')}
        self.status = {t: [] for t in ('drive/status', 'brake/status', 'gear_pair/status')}
        self.clock = []
        self.received_ns = []       # wall time of reception of every truth/plant block
        self.subscriptions = {}
        for t in BLOCK_TOPICS:
            self.subscriptions[t] = self.node.create_subscription(
                Float64MultiArray, t, lambda m, t=t: self._on_block(t, m), BLOCK_QOS)
        for t, typ in (('joint_states', JointState), ('input_wrench', WrenchStamped),
                       ('output_wrench', WrenchStamped), ('imu', Imu)):
            self.subscriptions[t] = self.node.create_subscription(
                typ, t, lambda m, t=t: self.typed[t].append(m), BLOCK_QOS)
        for t in self.status:
            self.subscriptions[t] = self.node.create_subscription(
                DiagnosticArray, t, lambda m, t=t: self.status[t].append(m), DEFAULT_QOS)
        self.node.create_subscription(Clock, '/clock', lambda m: self.clock.append(m), DEFAULT_QOS)
        self.setpoint_pub = self.node.create_publisher(Float64, 'drive/setpoint_rpm', DEFAULT_QOS)

    def spin_until(self, condition, timeout_s, procs=None):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if condition():
                return True
            if procs is not None:
                dead = {n: p.poll() for n, p in procs.procs.items() if p.poll() is not None}
                assert not dead, 'node exited: %s\n%s' % (dead, '\n'.join(procs.log(n) for n in dead))
        return False

    def _on_block(self, topic, msg):
        self.blocks[topic].append(msg_to_block(msg))
        if topic == 'truth/plant':
            self.received_ns.append(time.time_ns())

    def refuse_before_start(self, procs, requests, answers, timeout_s=60.0):
        """Publish bad ``requests`` ({publisher: [value, ...]}) to the actuators before gear_pair starts,
        and wait for their ``answers`` ({status topic: rejections}) on the statuses they publish at once."""
        topics = list(answers) + ['drive/block', 'brake/block']
        assert self.spin_until(lambda: self.matched(topics) and all(
            pub.get_subscription_count() > 0 for pub in requests), timeout_s, procs), 'actuators not matched'
        self.spin_until(lambda: False, 1.0)      # the actuators' side of the matches, not observable here
        for pub, values in requests.items():
            for value in values:
                pub.publish(Float64(data=value))
        assert self.spin_until(lambda: all(any(status_values(m)['rejections'] == str(n) for m in self.status[topic])
                                           for topic, n in answers.items()), timeout_s, procs), {
            topic: [m.status[0].message for m in self.status[topic]] for topic in answers}

    def matched(self, topics):
        """True when each subscription in ``topics`` is matched with a publisher."""
        return all(self.subscriptions[t].get_publisher_count() > 0 for t in topics)

    def last_seq(self, topic):
        return self.blocks[topic][-1].seq if self.blocks[topic] else -1

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture(scope='module')
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def write_scenario(path, ops):
    lines = ['scenario:', '  description: test', '  plant: {model: %s}' % PAPER_MODEL, '  operating_points:']
    lines += ['    - {pinion_speed_rpm: %r, input_torque_nm: %r, duration_s: %r}' % op for op in ops]
    path.write_text('\n'.join(lines) + '\n')
    return str(path)


def run_suite(context, tmp_dir, scenario, speed_up, duration_s, predictor=False, sensors=SENSORS):
    """Suite in lockstep; returns (collector data, {node: (exit code, log)})."""
    collector = Collector(context)
    procs = Procs(tmp_dir)
    common = ['use_sim_time:=true']
    n_blocks = int(round(duration_s / BLOCK_S))
    try:
        for s in sensors:
            procs.start(s, s, common)
        procs.start('servo_drive', 'servo_drive', common + ['scenario:=' + scenario])
        procs.start('brake', 'brake', common + ['scenario:=' + scenario])
        gates = ['truth/plant=%d' % (3 + len(sensors))]
        if predictor:
            gates.append('daq/torque=2')
            procs.start('predictor', 'gear_pair', ['mode:=predictor', 'model:=' + PAPER_MODEL],
                        namespace='/predictor')
        # the collector must be matched with every publisher before block 0 (gear_pair's gates
        # only see subscriber counts, not the matching between two other processes)
        outputs = ['drive/status', 'brake/status'] + [t for s in sensors for t in SENSOR_TOPICS[s]] + (
            ['/predictor/predicted'] if predictor else [])
        assert collector.spin_until(lambda: collector.matched(outputs), 60.0, procs), outputs
        procs.start('gear_pair', 'gear_pair', common + [
            'scenario:=' + scenario, 'speed_up:=%r' % speed_up, 'duration_s:=%r' % duration_s,
            'start_subscribers:=[%s]' % ','.join("'%s'" % g for g in gates)])
        topics = ['truth/plant'] + [SENSOR_TOPICS[s][0] for s in sensors] + (
            ['/predictor/predicted'] if predictor else [])
        done = collector.spin_until(
            lambda: all(collector.last_seq(t) >= n_blocks - 1 for t in topics), 120.0, procs)
        collector.spin_until(lambda: False, 0.3)
        assert done, {t: collector.last_seq(t) for t in topics}
    finally:
        # half the nodes get SIGINT, half SIGTERM: both must end cleanly
        exits = procs.stop(lambda name: os_signal.SIGINT if name in ('gear_pair', 'encoders', 'brake')
                           else os_signal.SIGTERM)
        collector.close()
    return collector, exits


def concat(blocks, t0_s=None, t1_s=None):
    """(time_s, data) of blocks whose first sample lies in [t0_s, t1_s)."""
    sel = [b for b in blocks if (t0_s is None or b.t0_ns >= t0_s * 1e9) and
           (t1_s is None or b.t0_ns < t1_s * 1e9)]
    t = np.concatenate([b.times_ns() for b in sel]) * 1e-9
    return t, np.concatenate([b.data for b in sel])


@pytest.fixture(scope='module')
def run(context, tmp_path_factory):
    tmp = tmp_path_factory.mktemp('suite')
    scenario = write_scenario(tmp / 'scenario.yaml', [(600.0, 5.0, STEP_S), (600.0, 10.0, RUN_S - STEP_S)])
    t = time.monotonic()
    collector, exits = run_suite(context, str(tmp), scenario, 0.0, RUN_S, predictor=True)
    collector.wall_s = time.monotonic() - t
    collector.exits = exits
    collector.scenario = scenario
    return collector


# ----------------------------------------------------------------------------- protocol

def test_every_node_exits_cleanly_on_sigint_and_sigterm(run):
    for name, (code, log) in run.exits.items():
        assert exited_cleanly(name, code, log), '%s exited with %s:\n%s' % (name, code, log)
        assert 'Traceback' not in log, '%s:\n%s' % (name, log)


@pytest.mark.parametrize('ros_args, named', [(['-p', 'drive_scale'], "'-p drive_scale'"),
                                              (['--params-file', '/no/such/params.yaml'], '--params-file /no/such/params.yaml')])
def test_malformed_ros_arguments_end_the_node_with_one_line_naming_them(ros_args, named):
    proc = subprocess.run([sys.executable, '-m', 'gear_bench.nodes.brake', '--ros-args'] + ros_args,
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr and named in proc.stderr, proc.stderr
    assert '-p name:=value' in proc.stderr and '/project/src' not in proc.stderr, proc.stderr


# a node whose destroy_node blocks in C with the GIL held, as Fast DDS was seen to (PyDLL keeps the GIL)
BLOCKED_TEARDOWN = """
import ctypes, sys, threading
from gear_bench.node_support.common import BenchNode, run_node
class Blocked(BenchNode):
    def __init__(self):
        super().__init__('blocked')
        self.create_timer(0.05, lambda: print('spinning', flush=True))
    def destroy_node(self):
        ctypes.PyDLL(None).sleep(120)
sys.exit(run_node(Blocked))
"""


def test_a_teardown_blocked_with_the_gil_held_ends_at_its_deadline_with_the_stacks():
    proc = subprocess.Popen([sys.executable, '-c', BLOCKED_TEARDOWN], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'spinning'
    proc.send_signal(os_signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=60)
    elapsed = time.monotonic() - t0
    assert proc.returncode == -TEARDOWN_DEADLINE_SIGNAL, (proc.returncode, err)
    assert TEARDOWN_DEADLINE_S <= elapsed < TEARDOWN_DEADLINE_S + 5, elapsed
    assert 'Timeout' in err and 'in destroy_node' in err and 'in _teardown' in err, err


def test_side_node_close_lets_the_callback_in_progress_end_on_a_live_node():
    """close() while a timer callback runs: the callback ends on a live node, the thread ends.
    (Shutting the context down first destroyed the node under the launcher sequencer's timer:
    InvalidHandle in CI, 2026-12-20.)"""
    side = SideNode('side_node_test', '/side_node_test')
    entered, outcome = threading.Event(), []

    def tick():
        entered.set()
        time.sleep(0.3)
        try:
            outcome.append(side.node.get_namespace())
        except Exception as exc:     # noqa: BLE001 - the failure this test is about
            outcome.append(exc)

    side.node.create_timer(0.05, tick)
    side.start()
    assert entered.wait(20)
    side.close()
    assert outcome and all(o == '/side_node_test' for o in outcome), outcome
    assert not side.context.ok()


def test_gear_pair_status_is_ok_through_a_healthy_lockstep_run(run):
    running = [m.status[0] for m in run.status['gear_pair/status'] if int(status_values(m)['blocks']) > 0]
    assert len(running) >= 3
    assert all(st.level == DiagnosticStatus.OK for st in running), sorted({(st.level, st.message) for st in running})


def test_sensor_blocks_share_the_plant_block_timing_without_gaps(run):
    plant = {b.seq: b.t0_ns for b in run.blocks['truth/plant']}
    n = int(round(RUN_S / BLOCK_S))
    assert sorted(plant) == list(range(n))
    assert all(plant[k] == k * 10_000_000 for k in plant)       # lockstep bench time from 0
    for topic in ('daq/encoders', 'daq/torque', 'daq/accel', '/predictor/predicted'):
        got = {b.seq: b.t0_ns for b in run.blocks[topic]}
        assert got == plant, topic
        assert {b.fs_hz for b in run.blocks[topic]} == {FS}
        assert {b.n_samples for b in run.blocks[topic]} == {500}
    # commands: seq k+2 is computed from plant block k and applies to block k+2 (PLC I/O cycle)
    for topic in ('drive/block', 'brake/block'):
        seqs = [b.seq for b in run.blocks[topic]]
        assert seqs == list(range(PLC_IO_DELAY_SCANS, PLC_IO_DELAY_SCANS + len(seqs))), topic
        assert all(b.t0_ns == b.seq * 10_000_000 for b in run.blocks[topic])
    # /clock: the end of the last integrated block, every clock_period_s of bench time
    period_ns = int(round(node_parameters(BENCH_YAML, 'gear_pair')['clock_period_s'] * 1e9))
    clock_ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in run.clock]
    assert clock_ns[:3] == [period_ns, 2 * period_ns, 3 * period_ns]


def test_typed_topics_at_50_hz_stamped_in_bench_time(run):
    n = int(round(RUN_S / BLOCK_S)) // 2
    for topic, msgs in run.typed.items():
        assert len(msgs) == n, topic
        stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs])
        np.testing.assert_allclose(np.diff(stamps), 0.02, atol=1e-9)
    js = run.typed['joint_states'][-1]
    assert js.name == ['pinion', 'wheel'] and js.velocity[0] == pytest.approx(62.83, rel=0.01)
    assert run.typed['input_wrench'][-1].wrench.torque.z == pytest.approx(10.0, rel=0.05)
    imu = run.typed['imu'][-1]
    assert imu.orientation_covariance[0] == -1.0 and math.isfinite(imu.linear_acceleration.y)


def test_lockstep_plant_is_a_pure_function_of_the_commands(run):
    """Replaying the recorded drive/brake commands offline reproduces truth/plant to the last bit."""
    p = node_parameters(BENCH_YAML, 'gear_pair')
    scenario = load_scenario(run.scenario)
    first = scenario.operating_points[0]
    plant = BenchPlant(scenario.plant_model(), FS, first.input_torque_nm, first.pinion_speed_rpm, True,
                       p['operating_point_update_s'], p['operating_point_tolerance'], p['speed_loop_bandwidth_hz'],
                       drag_torque_nm=p['drag_torque_nm'])
    reference = {b.seq: speed_reference_rad_s(b.channel('speed_reference[rpm]')[0], b.channel('drive_enabled[-]')[0])
                 for b in run.blocks['drive/block']}
    brake = {b.seq: b.data[0, 0] for b in run.blocks['brake/block']}
    for block in run.blocks['truth/plant']:      # before the first command: drive off, no brake
        replay = plant.advance(500, 0.0, brake.get(block.seq, 0.0), speed_reference_rad_s=reference.get(block.seq))
        np.testing.assert_array_equal(replay, block.data, err_msg='block %d' % block.seq)
    assert block.channels == CHANNELS


def test_bench_plant_keeps_its_stiffness_when_the_model_refuses_an_operating_point():
    """A load the model has no stiffness for (50 N m: real contact ratio >= 2; a run-away real-time
    plant reached such points) is counted, the stiffness kept, and the plant runs on (it used to
    raise and stop gear_pair)."""
    plant = BenchPlant(GearPairModel.from_yaml(PAPER_MODEL), FS, 5.0, 600.0, False, 0.01, 0.05)
    plant.restart(5.0, 600.0)
    for _ in range(6):      # the window closes after the first block; its rebuild is due REBUILD_DELAY_S later
        data = plant.advance(500, 50.0, 50.0 * 37 / 21, speed_reference_rad_s=20 * math.pi)
    assert plant.rebuild_failures >= 1 and 'contact ratio' in plant.last_rebuild_error
    assert plant.stepper.input_torque_nm == pytest.approx(5.0) and np.all(np.isfinite(data))


def test_sensor_nodes_equal_the_offline_sensor_models(run):
    """What gear_model.bench.sensors computes from the same plant samples is what the nodes published."""
    models = {'daq/encoders': EncoderModel.from_mapping(node_parameters(BENCH_YAML, 'encoders')),
              'daq/torque': TorqueMeterModel.from_mapping(node_parameters(BENCH_YAML, 'torque_meters')),
              'daq/accel': AccelerometerModel.from_mapping(node_parameters(BENCH_YAML, 'accelerometer'))}
    for topic, model in models.items():
        for plant, measured in zip(run.blocks['truth/plant'], run.blocks[topic]):
            np.testing.assert_array_equal(model.measure(plant.channels, plant.data), measured.data)
        assert measured.channels == model.CHANNELS


def test_results_do_not_depend_on_the_speed_up(run, context, tmp_path):
    """The same scenario at speed_up 1 (wall-clock paced) gives bit-identical blocks."""
    duration = 1.0
    collector, exits = run_suite(context, str(tmp_path), run.scenario, 1.0, duration, sensors=('encoders',))
    assert all(exited_cleanly(n, code, log) for n, (code, log) in exits.items()), exits
    n = int(round(duration / BLOCK_S))
    for topic in ('truth/plant', 'daq/encoders', 'drive/block', 'brake/block'):
        slow = {b.seq: b.data for b in collector.blocks[topic] if b.seq < n}
        fast = {b.seq: b.data for b in run.blocks[topic] if b.seq < n}
        assert set(slow) == set(fast) and len(slow) >= n - PLC_IO_DELAY_SCANS, topic
        for seq in slow:
            np.testing.assert_array_equal(slow[seq], fast[seq], err_msg='%s seq %d' % (topic, seq))


# ----------------------------------------------------------------------------- physics on measured topics

def test_output_shaft_runs_at_5_68_hz_at_600_rpm(run):
    t, enc = concat(run.blocks['daq/encoders'], 1.8, STEP_S)
    f_wheel = np.polyfit(t, enc[:, 3], 1)[0] / (2 * math.pi)
    f_pinion = np.polyfit(t, enc[:, 2], 1)[0] / (2 * math.pi)
    assert f_wheel == pytest.approx(5.68, abs=0.05)
    assert f_pinion == pytest.approx(10.0, abs=0.05)


def harmonic_comb_fundamental(x, fs, f_lo, f_hi, n_harmonics=10):
    """Fundamental maximising the summed spectrum at its first harmonics, and the padded spectrum."""
    n = len(x)
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(n), 8 * n))
    freq = np.fft.rfftfreq(8 * n, 1 / fs)
    candidates = np.arange(f_lo, f_hi, 0.02)
    comb = [np.interp(np.arange(1, n_harmonics + 1) * f, freq, spec).sum() for f in candidates]
    return candidates[int(np.argmax(comb))], freq, spec


def test_accelerometer_mesh_peak_at_210_hz_at_600_rpm(run):
    """Mesh frequency 210 Hz +- 1 Hz from the measured accelerometer spectrum.

    The mesh family is found with a harmonic comb in 150-300 Hz (z1 * 10 Hz
    +- 30 %); its fundamental's local peak must sit at 210 +- 1 Hz and stand
    out of the noise. The strongest mesh *harmonic* is a higher order (as in
    the paper, Fig. 24: 5 fm), reported in the assertion message.
    """
    t, acc = concat(run.blocks['daq/accel'], 1.8, STEP_S)
    for col in range(2):
        f_comb, freq, spec = harmonic_comb_fundamental(acc[:, col], FS, 150.0, 300.0)
        band = (freq > f_comb - 10) & (freq < f_comb + 10)
        f_peak = freq[band][np.argmax(spec[band])]
        floor = np.median(spec[(freq > 150) & (freq < 300)])
        orders = [np.interp(k * f_peak, freq, spec) for k in range(1, 15)]
        msg = 'channel %d: comb %.2f Hz, peak %.2f Hz, strongest mesh order %d' % (
            col, f_comb, f_peak, 1 + int(np.argmax(orders)))
        assert f_comb == pytest.approx(210.0, abs=1.0), msg
        assert f_peak == pytest.approx(210.0, abs=1.0), msg
        assert spec[band].max() > 10 * floor, msg


def test_mean_dte_from_encoders_matches_static_deflection(run):
    """Mean measured DTE = mean static deflection F / k(theta1) from gear_model, within 5 %.

    Measured: encoder angles (+ half a count: floor-type counting reads -1/2
    count on average) on the line of action, F = measured input torque / rb1.
    The encoders are zeroed at rest with the flanks touching, so the measured
    DTE is the deflection plus the change of the thermal half backlash since
    then (the plant's stiffness and backlash start at the first operating
    point, 5 N m / 600 rpm). Static deflection = mean over a mesh cycle of
    F / k(theta1) (the harmonic mean of k, which is what a quasi-static mesh
    shows; F / mean(k) is ~8 % lower and printed for reference).
    """
    model = GearPairModel.from_yaml(PAPER_MODEL)
    geo = GearGeometry.from_parameters(model.params)
    count = 2 * math.pi / 14400
    reference = model.build_spec(5.0, 600.0)
    theta = np.linspace(0, 2 * math.pi / 21, 4000, endpoint=False)
    for t0, t1 in ((1.8, STEP_S), (STEP_S + 1.5, RUN_S)):
        _, enc = concat(run.blocks['daq/encoders'], t0, t1)
        _, tq = concat(run.blocks['daq/torque'], t0, t1)
        dte = geo.rb1 * (enc[:, 2] + count / 2) - geo.rb2 * (enc[:, 3] + count / 2)
        torque = tq[:, 0].mean()
        rpm = tq[:, 2].mean()
        spec = model.build_spec(torque, rpm)
        force = torque / geo.rb1
        static = force * np.mean(1.0 / spec.mesh_stiffness(theta))
        expected = static + spec.half_backlash_m - reference.half_backlash_m
        msg = ('%.2f N m: measured %.4g m, F<1/k> %.4g m (+ backlash shift %.3g m), F/k_mean %.4g m'
               % (torque, dte.mean(), static, spec.half_backlash_m - reference.half_backlash_m,
                  force / spec.mean_stiffness_n_m))
        assert dte.mean() == pytest.approx(expected, rel=0.05), msg


def test_brake_torque_follows_the_setpoint_step_with_its_configured_lags(run):
    """Program step 5 -> 10 N m input torque: wheel torque = ramp (soft start) through the two lags.

    Expected: the continuous response (scipy lsim) of 1 / ((t1 s + 1)(t2 s + 1)) to
    the ramped setpoint, on the rising branch of the hysteresis.
    """
    p = BrakeParameters.from_mapping(node_parameters(BENCH_YAML, 'brake'))
    torque = {b.seq: b.data[0, 0] for b in run.blocks['brake/block']}
    # first command computed with the new setpoint: from the plant block ending at STEP_S
    step_seq = int(round(STEP_S / BLOCK_S)) - 1 + PLC_IO_DELAY_SCANS
    before = torque[step_seq - 1]
    half_h = 0.5 * p.hysteresis_current_a * p.torque_per_current_n_m_per_a
    low, high = 5.0 * 37 / 21, 10.0 * 37 / 21
    assert before == pytest.approx(low - half_h, rel=1e-3)
    t1, t2 = p.current_time_constant_s, p.torque_time_constant_s
    seqs = np.arange(step_seq, step_seq + 150)
    t = (seqs - step_seq + 1) * BLOCK_S
    t_fine = np.linspace(0.0, t[-1], 20001)
    ramp = np.minimum(p.torque_ramp_rate_n_m_per_s * t_fine, high - low)
    _, response, _ = signal.lsim(([1.0], [t1 * t2, t1 + t2, 1.0]), ramp, t_fine)
    expected = before + np.interp(t, t_fine, response)
    measured = np.array([torque[s] for s in seqs])
    assert np.max(np.abs(measured - expected)) < 0.05 * (high - low)
    assert measured[-1] == pytest.approx(high - half_h, rel=2e-3)
    half = before + 0.5 * (high - low)
    t50, t50_expected = t[np.argmax(measured >= half)], t[np.argmax(expected >= half)]
    assert abs(t50 - t50_expected) <= 1.5 * BLOCK_S
    assert t50 > 0.5 * (high - low) / p.torque_ramp_rate_n_m_per_s + 0.5 * (t1 + t2)   # it lags


def test_drive_holds_speed_under_the_load_step(run):
    """Measured input speed (torque-meter tachometer) around the 5 -> 10 N m brake step."""
    _, before = concat(run.blocks['daq/torque'], 1.8, STEP_S)
    _, during = concat(run.blocks['daq/torque'], STEP_S, STEP_S + 1.5)
    _, after = concat(run.blocks['daq/torque'], STEP_S + 1.5, RUN_S)
    assert before[:, 2].mean() == pytest.approx(600.0, rel=0.002)
    assert after[:, 2].mean() == pytest.approx(600.0, rel=0.002)
    assert during[:, 2].min() > 0.97 * 600.0
    assert after[:, 0].mean() == pytest.approx(10.0, rel=0.05)      # and the load did step


def test_predictor_follows_the_measured_speed(run):
    _, measured = concat(run.blocks['daq/torque'], 1.8, RUN_S)
    _, predicted = concat(run.blocks['/predictor/predicted'], 1.8, RUN_S)
    speed = predicted[:, CHANNELS.index('pinion_speed[rad/s]')] * 30 / math.pi
    assert np.mean(speed) == pytest.approx(np.mean(measured[:, 2]), rel=0.005)
    status = run.status['gear_pair/status']
    assert status, 'no gear_pair/status'


# ----------------------------------------------------------------------------- interlocks

def status_values(msg):
    return {kv.key: kv.value for kv in msg.status[0].values}


def test_drive_refuses_900_rpm_and_the_watchdog_ramps_down(context, tmp_path):
    collector = Collector(context)
    procs = Procs(str(tmp_path))
    common = ['use_sim_time:=true']
    try:
        procs.start('servo_drive', 'servo_drive', common + ['setpoint_rpm:=150.0', 'watchdog_timeout_s:=0.5'])
        procs.start('brake', 'brake', common + ['setpoint_nm:=2.0'])
        # refused before block 0, so that its place in bench time does not depend on the machine's load
        collector.refuse_before_start(procs, {collector.setpoint_pub: [900.0]}, {'drive/status': 1})
        procs.start('gear_pair', 'gear_pair', common + [
            'speed_up:=1.0', 'duration_s:=1.5', "start_subscribers:=['truth/plant=3']"])
        assert collector.spin_until(lambda: collector.last_seq('drive/block') >= 150, 30.0, procs)
        collector.spin_until(lambda: False, 0.2)
    finally:
        exits = procs.stop(lambda name: os_signal.SIGTERM)
        collector.close()
    assert all(exited_cleanly(n, code, log) for n, (code, log) in exits.items()), exits
    drive_log = exits['servo_drive'][1]
    status = collector.status['drive/status']
    # the refusal stays in every status (last_rejection) and is its message (WARN) until the watchdog trips
    reason = status_values(status[0])['last_rejection']
    assert '900' in reason and '800' in reason and 'permissible' in reason
    assert all(status_values(m)['last_rejection'] == reason and status_values(m)['rejections'] == '1'
               for m in status)
    assert '900' in drive_log                    # logged with the reason
    before = [m for m in status if status_values(m)['state'] != 'watchdog']
    assert all(m.status[0].level == DiagnosticStatus.WARN and m.status[0].message == reason
               and status_values(m)['setpoint[rpm]'] == '150.0' for m in before)   # the old setpoint stays
    speeds = {b.seq: b.channel('motor_speed[rpm]')[0] / 5.0 for b in collector.blocks['drive/block']}   # input shaft rpm
    before_trip = [speeds[s] for s in range(38, 49) if s in speeds]   # 0.38-0.48 s, before the watchdog
    assert before_trip and all(v == pytest.approx(150.0, rel=0.03) for v in before_trip)   # on the 150 rpm setpoint
    tripped = [m for m in status if status_values(m)['state'] == 'watchdog']
    assert tripped and tripped[0].status[0].level == DiagnosticStatus.ERROR
    t_trip = tripped[0].header.stamp.sec + tripped[0].header.stamp.nanosec * 1e-9
    assert t_trip == pytest.approx(0.5, abs=0.03)                    # parameter setpoint at t = 0
    assert all(status_values(m)['setpoint[rpm]'] == '0.0' for m in tripped)
    assert max(speeds[s] for s in speeds if s > 100) < 5.0           # ramped down to standstill


def test_a_setpoint_set_with_ros2_param_set_stands_past_the_watchdog(context, tmp_path):
    """`ros2 param set /bench/servo_drive setpoint_rpm 200` on a running bench (its set_parameters
    service): the drive runs up to 200 rpm and stays there, three watchdog timeouts on, with no
    setpoint stream (with the real ros2 CLI it ramped down after 1 s before the fix)."""
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    collector = Collector(context)
    procs = Procs(str(tmp_path))
    common = ['use_sim_time:=true']
    try:
        procs.start('servo_drive', 'servo_drive', common + ['watchdog_timeout_s:=0.5'])
        procs.start('brake', 'brake', common + ['setpoint_nm:=2.0'])
        procs.start('gear_pair', 'gear_pair', common + [
            'speed_up:=1.0', 'duration_s:=8.0', "start_subscribers:=['truth/plant=3']"])
        assert collector.spin_until(lambda: collector.last_seq('drive/block') >= 20, 30.0, procs)
        client = collector.node.create_client(SetParameters, 'servo_drive/set_parameters')
        assert client.wait_for_service(timeout_sec=20)
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=200.0)
        future = client.call_async(SetParameters.Request(parameters=[ParameterMsg(name='setpoint_rpm', value=value)]))
        assert collector.spin_until(future.done, 20.0, procs) and future.result().results[0].successful
        set_at = collector.last_seq('drive/block')
        # 2.5 s on, five watchdog timeouts (the set may come late on a loaded machine: the run is 8 s)
        assert set_at + 250 < 800, set_at
        assert collector.spin_until(lambda: collector.last_seq('drive/block') >= set_at + 250, 60.0, procs)
    finally:
        exits = procs.stop(lambda name: os_signal.SIGTERM)
        collector.close()
    assert all(exited_cleanly(n, code, log) for n, (code, log) in exits.items()), exits
    after = [m for m in collector.status['drive/status'] if float(status_values(m)['setpoint[rpm]']) == 200.0]
    assert after and all(status_values(m)['state'] != 'watchdog' for m in collector.status['drive/status'])
    assert status_values(after[-1])['setpoint_source'] == 'parameter'
    speeds = {b.seq: b.channel('motor_speed[rpm]')[0] / 5.0 for b in collector.blocks['drive/block']}
    # from 1.5 s (three timeouts) after the set to 2.5 s: still at 200 rpm
    assert any(s >= set_at + 250 for s in speeds), (set_at, max(speeds))
    assert all(v == pytest.approx(200.0, rel=0.03) for s, v in speeds.items() if set_at + 150 <= s <= set_at + 250), \
        speeds


# ----------------------------------------------------------------------------- parameters

BAD_PARAMETERS = [
    ('servo_drive', ['max_speed_rmp:=800.0'], 'max_speed_rmp'),            # unknown name
    ('brake', ['rated_torque_n_m:=big'], 'rated_torque_n_m'),              # wrong type
    ('encoders', ['pulses_per_rev:=0'], 'pulses_per_rev'),                 # out of range
    ('torque_meters', ['seed:=1.5'], 'seed'),                              # wrong type
    ('accelerometer', ['loa_damping_ratio:=-1.0'], 'loa_damping_ratio'),   # out of range
    ('gear_pair', ['mode:=simulator'], 'mode'),                            # not a choice
    ('gear_pair', ['scenario:=config/scenarios/no_such.yaml'], 'scenario'),   # missing file
]


def test_bad_parameters_fail_at_start_naming_the_parameter(tmp_path):
    bad_file = tmp_path / 'bad.yaml'
    bad_file.write_text('/**/brake:\n  ros__parameters:\n    torque_time_constnt_s: 0.1\n'
                        '/**/brak:\n  ros__parameters:\n    rated_torque_n_m: 50.0\n')
    cases = [(node, node_cmd(node, params), name) for node, params, name in BAD_PARAMETERS]
    cases.append(('brake', node_cmd('brake', params_file=str(bad_file)), 'torque_time_constnt_s'))
    procs = [(node, name, subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                           text=True)) for node, cmd, name in cases]
    for node, name, proc in procs:
        out, err = proc.communicate(timeout=60)
        assert exited_cleanly(node, proc.returncode, err, EXIT_PARAMETER_ERROR), (node, name, proc.returncode, err)
        assert "parameter '%s'" % name in err and 'Traceback' not in err, (node, err)
        if name == 'torque_time_constnt_s':      # a section no node can match is reported too
            assert "section '/**/brak' matches no bench node" in err, err


# ----------------------------------------------------------------------------- real time

def test_real_time_mode_paces_on_the_wall_clock_and_reports_its_lag(context, tmp_path):
    collector = Collector(context)
    procs = Procs(str(tmp_path))
    try:
        procs.start('servo_drive', 'servo_drive', ['setpoint_rpm:=300.0'])
        procs.start('brake', 'brake', ['setpoint_nm:=2.0'])
        procs.start('gear_pair', 'gear_pair', ['duration_s:=2.0', 'status_rate_hz:=10.0',
                                               "start_subscribers:=['truth/plant=3','gear_pair/status=1']"])
        assert collector.spin_until(lambda: collector.last_seq('truth/plant') >= 199, 60.0, procs)
        collector.spin_until(lambda: False, 0.3)
    finally:
        exits = procs.stop(lambda name: os_signal.SIGINT)
        collector.close()
    assert all(exited_cleanly(n, code, log) for n, (code, log) in exits.items()), exits
    plant = collector.blocks['truth/plant']
    t0 = plant[0].t0_ns
    assert abs(t0 - collector.received_ns[0]) < 2e9                # DAQ time is wall-clock time
    assert [b.t0_ns - t0 for b in plant] == [k * 10_000_000 for k in range(len(plant))]   # no skips
    # paced on the wall clock: no block is published before its last sample's time has passed
    # (a block late after a stall is allowed, counted as lag/overrun on the status)
    early_ns = [b.t0_ns + 10_000_000 - r for b, r in zip(plant, collector.received_ns)]
    assert max(early_ns) < 1_000_000, max(early_ns)
    values = status_values(collector.status['gear_pair/status'][-1])
    assert values['lockstep'] == 'False'
    # running healthy: OK from block 0 on (the start gates' "waiting for" was kept and said WARN);
    # a block late on a loaded machine may say "lagging", which is the truth
    running = [m for m in collector.status['gear_pair/status'] if int(status_values(m)['blocks']) > 0]
    assert running and all(m.status[0].level == DiagnosticStatus.OK or m.status[0].message.startswith('lagging')
                           for m in running), sorted({(m.status[0].level, m.status[0].message) for m in running})
    # the first second is the start-up's (counted apart, no WARN); after it, this test's drive and brake,
    # two processes in real time beside the collector, may be late for many blocks (see below): a WARN then
    # is the truth, and it says how many
    startup = [m.status[0] for m in running if int(status_values(m)['blocks']) <= STARTUP_BLOCKS]
    assert startup and all(st.level == DiagnosticStatus.OK for st in startup), [st.message for st in startup]
    assert {'overruns', 'lag[s]', 'max_lag[s]', 'p99_lag[s]', 'late_commands', 'real_time_factor[-]'} <= set(values)
    assert 0.0 <= float(values['p99_lag[s]']) <= float(values['max_lag[s]'])
    assert float(values['real_time_factor[-]']) == pytest.approx(1.0, abs=0.1)
    # commands are taken after the wait for the block's window: most blocks get their own
    # command (taking them before the wait made every command one block late: 2 per block)
    assert int(values['late_commands']) < 0.75 * 2 * int(values['blocks']), values


# ----------------------------------------------------------------------------- predictor robustness

def test_predictor_skips_bad_measured_blocks_and_seq_gaps_with_a_counted_warning(context, tmp_path):
    """An absurd measured speed (a run-away bench: 1e5 rpm is beyond the model's speed range), a
    non-finite torque and a seq gap are skipped with a WARN status and counters; the predictor
    keeps predicting the good blocks (before the fix the absurd speed killed it)."""
    collector = Collector(context, namespace='/predictor')
    pub = collector.node.create_publisher(Float64MultiArray, 'daq/torque', BLOCK_QOS)
    procs = Procs(str(tmp_path))
    channels = TorqueMeterModel.CHANNELS
    bad_speed, bad_torque, gap = 10, 11, (14, 15)
    sent = [k for k in range(40) if k not in gap]
    try:
        procs.start('predictor', 'gear_pair', ['mode:=predictor', 'model:=' + PAPER_MODEL,
                                               'measured_namespace:=/predictor'], namespace='/predictor')
        assert collector.spin_until(lambda: pub.get_subscription_count() > 0 and collector.matched(
            ['/predictor/predicted']) and any(
            status_values(m).get('measured_publishers') == '1' for m in collector.status['gear_pair/status']),
            60.0, procs)
        for k in sent:
            data = np.tile([5.0, 5.0 * 37 / 21, 600.0, 600.0 * 21 / 37], (500, 1))
            if k == bad_speed:
                data[386, 2] = 1e5
            if k == bad_torque:
                data[3, 0] = np.nan
            pub.publish(block_to_msg(k * 10_000_000, FS, k, channels, data))
        assert collector.spin_until(lambda: collector.last_seq('/predictor/predicted') >= sent[-1], 60.0, procs)
        collector.spin_until(lambda: False, 0.5)
        assert procs.procs['predictor'].poll() is None, procs.log('predictor')   # still running
    finally:
        exits = procs.stop()
        collector.close()
    assert exited_cleanly('predictor', *exits['predictor']), exits
    predicted = collector.blocks['/predictor/predicted']
    assert [b.seq for b in predicted] == [k for k in sent if k not in (bad_speed, bad_torque)]
    speed = np.concatenate([b.channel('pinion_speed[rad/s]') for b in predicted]) * 30 / math.pi
    assert np.all(np.abs(speed - 600.0) < 30.0)          # the held inputs kept the model in step
    status = collector.status['gear_pair/status']
    warned = [m for m in status if m.status[0].level == DiagnosticStatus.WARN]
    assert any("seq 10: outside the model's input range (speed_reference_rad_s[386]" in m.status[0].message
               for m in warned), [m.status[0].message for m in status]
    assert any('non-finite input_torque' in m.status[0].message for m in warned)
    assert any('2 measured blocks missing before seq 16' in m.status[0].message for m in warned)
    last = status_values(status[-1])
    assert last['rejected_blocks'] == '2' and last['missing_blocks'] == '2', last
    assert 'seq 10' in exits['predictor'][1] and 'Traceback' not in exits['predictor'][1]
