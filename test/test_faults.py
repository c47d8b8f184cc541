"""Faults injected on purpose (docs/reliability.md): what the bench, `gear-bench up` and the bag do.

Every case runs real node processes. Waits are on events (the recorder's
sidecar counts, status messages, process exits), not on wall time.
"""
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64

from gear_bench.bags import recording
from gear_bench.bags.reader import read_bag
from gear_bench.commands import bag_recover
from gear_bench.launcher import SUITE
from gear_bench.node_support.ros_io import DEFAULT_QOS
from gear_model.bench.blocks import parse_sample_label
from processes import stop
from test_nodes import Collector, Procs, context, exited_cleanly, status_values  # noqa: F401 (context: a fixture)

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MEASURED = ('daq/encoders', 'daq/torque', 'daq/accel', 'drive/block', 'brake/block')


class Up:
    """`gear-bench up` in its own process, as a user runs it."""

    def __init__(self, tmp_path, *args, name='up', sigint_ignored=False):
        self.bag = str(tmp_path / (name + '_bag'))
        self.log_dir = str(tmp_path / (name + '_logs'))
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'gear_bench.cli', 'up', '--log-dir', self.log_dir] + list(args),
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None)
        self.pids = {}

    def wait_started(self, timeout_s=120.0):
        """Read stdout up to the 'started:' line; return {node: pid}."""
        deadline = time.monotonic() + timeout_s
        for line in self.proc.stdout:
            if line.startswith('started: '):
                for item in line[len('started: '):].strip().split(', '):
                    name, pid = item.split(' (pid ')
                    self.pids[name] = int(pid.rstrip(')'))
                return self.pids
            assert time.monotonic() < deadline, 'gear-bench up did not start'
        raise AssertionError('gear-bench up ended before starting: %s' % self.proc.stderr.read())

    def recorded(self, topic='daq/encoders'):
        """Blocks of ``topic`` the recorder counted at its last flush."""
        side = recording.read_sidecar(self.bag) or {}
        return ((side.get('topics') or {}).get('/bench/' + topic) or {}).get('received', 0)

    def wait_recorded(self, n_blocks, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while self.recorded() < n_blocks:
            assert self.proc.poll() is None, self.proc.communicate()
            assert time.monotonic() < deadline, 'recorder at %d blocks' % self.recorded()
            time.sleep(0.05)
        side = recording.read_sidecar(self.bag)
        return {t: c['received'] for t, c in side['topics'].items()}

    def finish(self, timeout_s=60.0):
        """(exit code, stdout, stderr) once it has ended; one still running after ``timeout_s``
        fails the test with its threads' stacks (SIGUSR1) and is killed, so that its bench does
        not run on into the next tests (its nodes get SIGTERM when it dies)."""
        code, out, err = stop(self.proc, None, timeout_s)
        if code == 'hung':
            raise AssertionError('gear-bench up still running %g s after its stop; killed; stderr (with '
                                 'its stacks):\n%s\nstdout:\n%s' % (timeout_s, err[-6000:], out[-2000:]))
        return code, out, err


def blocks_in_bag(bag, topics=tuple('/bench/' + t for t in MEASURED)):
    """(topic, seq, time the recorder received it [s]) of each block of ``topics`` in a bag, in log order."""
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as r:
        for conn, t_ns, raw in r.messages(connections=[c for c in r.connections if c.topic in topics]):
            label = r.deserialize(raw, conn.msgtype).layout.dim[0].label
            yield conn.topic, parse_sample_label(label)[2], t_ns * 1e-9


def seqs_in_bag(bag):
    """{topic: [seq, ...]} of the block topics in a bag."""
    out = {}
    for topic, seq, _ in blocks_in_bag(bag):
        out.setdefault(topic, []).append(seq)
    return out


def test_up_started_with_sigint_ignored_still_stops_cleanly_on_sigint(tmp_path):
    """A background job of a script (`gear-bench up ... &`, nohup) inherits SIGINT ignored, and
    Python then sets no KeyboardInterrupt handler: `kill -INT` must stop the bench all the same
    (a suite run started that way once had this launcher run on into the next tests)."""
    up = Up(tmp_path, '--duration', 'inf', '--record', str(tmp_path / 'up_bag'), sigint_ignored=True)
    up.wait_started()
    up.wait_recorded(100)
    up.proc.send_signal(signal.SIGINT)
    rc, out, err = up.finish()
    assert rc == 0, out + err
    assert 'interrupted, stopping' in out and 'stopped cleanly' in out, out


# ----------------------------------------------------------------------------- a node killed with -9

@pytest.mark.parametrize('node', SUITE + ('recorder',))
def test_a_node_killed_with_sigkill_stops_the_bench_and_keeps_everything_recorded_before(node, tmp_path):
    up = Up(tmp_path, '--duration', '30', '--record', str(tmp_path / 'up_bag'))
    pids = up.wait_started()
    before = up.wait_recorded(100)                 # >= 1 s of blocks flushed to the bag
    os.kill(pids[node], signal.SIGKILL)
    rc, out, err = up.finish()
    assert rc == 1, out + err
    assert 'node %s exited with code -9 (killed by SIGKILL) while the bench was running: the bench was stopped' \
        % node in err, err
    others = [n for n in pids if n != node]
    assert not [n for n in others if 'node %s exited' % n in err or '%s exited with code' % n in err], err
    if node == 'recorder':
        assert 'bag-recover %s' % up.bag in err
        assert bag_recover.recover(up.bag)['counts']
    data = read_bag(up.bag)                         # the bag is closed (or recovered) and readable
    seqs = seqs_in_bag(up.bag)
    for topic, n in before.items():
        if topic.split('/bench/', 1)[1] in MEASURED:
            got = seqs[topic]
            first = got[0]
            assert got == list(range(first, first + len(got))), topic   # no hole before the stop
            assert len(got) >= n, (topic, len(got), n)                 # nothing recorded before the fault lost
    assert data.measured('daq/encoders').n_blocks >= before['/bench/daq/encoders']


# ----------------------------------------------------------------------------- a sensor stream stalls

def test_a_sensor_stream_that_stops_for_half_a_second_is_named_stale_and_nothing_is_lost(tmp_path):
    """Three stops of the accelerometer, 2 s apart. Once in a full run the whole bench stood still
    with the stopped node (every stream 0.5 s late in the bag, not the accelerometer alone): such a
    stop is no stall of one input, so the test judges the stops from the bag and requires one."""
    up = Up(tmp_path, '--duration', '8', '--record', str(tmp_path / 'up_bag'))
    pids = up.wait_started()
    for n_blocks in (100, 300, 500):
        up.wait_recorded(n_blocks)
        os.kill(pids['accelerometer'], signal.SIGSTOP)     # the accelerometer's DAQ channel stops ...
        time.sleep(0.5)
        os.kill(pids['accelerometer'], signal.SIGCONT)     # ... and resumes with its backlog
    rc, out, err = up.finish()
    assert rc == 0, out + err
    seqs = seqs_in_bag(up.bag)
    assert seqs['/bench/daq/accel'] == list(range(800)), out + err   # every block recorded
    times = {'/bench/daq/accel': {}, '/bench/daq/encoders': {}}
    for topic, seq, t_s in blocks_in_bag(up.bag, tuple(times)):
        times[topic][seq] = t_s
    late = [s for s in range(800) if times['/bench/daq/accel'][s] - times['/bench/daq/encoders'][s] > 0.3]
    stalls = [s for i, s in enumerate(late) if i == 0 or s - late[i - 1] > 50]     # first seq of each
    assert stalls, 'no stop stalled the accelerometer alone'
    stale = []
    with AnyReader([Path(up.bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as r:
        conns = [c for c in r.connections if c.topic == '/bench/analysis/metrics']
        for conn, _, raw in r.messages(connections=conns):
            status = r.deserialize(raw, conn.msgtype).status[0]
            if status.message.startswith('stale input'):
                stale.append(status)
    # other streams may be late too on a loaded machine; the stopped one must be among the stale inputs
    named = [s for s in stale
             if 'daq/accel' in {kv.key: kv.value for kv in s.values}['stale_inputs'].split(',')]
    assert all('daq/accel' in s.message and s.level == 1 for s in named)   # WARN (rosbags: the byte as int)
    waiting = [int({kv.key: kv.value for kv in s.values}['waiting_seq']) for s in named]
    for first in stalls:                            # each stall of the accelerometer alone is named
        assert any(first - 5 <= w <= first + 50 for w in waiting), (stalls, [s.message for s in stale])
    with open(os.path.join(up.log_dir, 'analyzer.log')) as f:
        analyzer_log = f.read()
    assert analyzer_log.count('daq/accel came again') >= len(stalls), analyzer_log


@pytest.mark.parametrize('node', ['gear_pair', 'analyzer'])
def test_ctrl_c_while_a_node_still_imports_ends_it_cleanly_with_one_line(node):
    """SIGINT 0.3 s after the start (its modules take 2-3 s to import): exit code 0, one line, no traceback
    (what `ros2 launch` shows for every node when Ctrl-C comes in the first seconds)."""
    # started as from a terminal: SIGINT at its default (a suite run as a background job inherits it
    # ignored, and a node leaves an ignored SIGINT alone, gear_bench/nodes/__init__.py)
    proc = subprocess.Popen([sys.executable, '-m', 'gear_bench.nodes.' + node, '--ros-args', '-r', '__ns:=/early'],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, (proc.returncode, err)
    assert 'Traceback' not in err and 'KeyboardInterrupt' not in err, err
    assert err.strip() == 'stopped by SIGINT while starting, before the node was up', err


def test_a_plant_that_falls_behind_real_time_says_so_and_a_healthy_start_does_not(tmp_path):
    """gear_pair stopped for 0.3 s: its blocks come late, and gear_pair/status says "lagging" with the
    overruns; its first second (start-up, counted apart) raises no WARN."""
    up = Up(tmp_path, '--duration', '5', '--record', str(tmp_path / 'up_bag'))
    pids = up.wait_started()
    up.wait_recorded(250)
    os.kill(pids['gear_pair'], signal.SIGSTOP)
    time.sleep(0.3)
    os.kill(pids['gear_pair'], signal.SIGCONT)
    rc, out, err = up.finish()
    assert rc == 0, out + err
    statuses = []
    with AnyReader([Path(up.bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as r:
        conns = [c for c in r.connections if c.topic == '/bench/gear_pair/status']
        for conn, _, raw in r.messages(connections=conns):
            st = r.deserialize(raw, conn.msgtype).status[0]
            statuses.append((int({kv.key: kv.value for kv in st.values}['blocks']), st))
    start = [st for blocks, st in statuses if 0 < blocks <= 100]
    assert start and not any(st.message.startswith('lagging') for st in start), [st.message for st in start]
    behind = [st for blocks, st in statuses if blocks > 250 and st.message.startswith('lagging')]
    assert behind and all(st.level == 1 for st in behind), [st.message for _, st in statuses]
    assert any(' 0 overrun' not in st.message for st in behind), [st.message for st in behind]
    last = {kv.key: kv.value for kv in statuses[-1][1].values}
    assert int(last['overruns']) >= 1 + int(last['startup_overruns'])


# ----------------------------------------------------------------------------- a second bench

def test_a_second_bench_on_the_same_namespace_is_refused_naming_the_other_bench(tmp_path):
    first = Up(tmp_path, '--duration', 'inf', name='first')
    first.wait_started()
    try:
        second = Up(tmp_path, '--duration', '3', '--record', str(tmp_path / 'second_bag'), name='second')
        rc, out, err = second.finish(timeout_s=120)
        assert rc == 1, out + err
        assert 'another bench is publishing on /bench in ROS_DOMAIN_ID=' in err, err
        assert '--namespace /bench2' in err
    finally:
        first.proc.send_signal(signal.SIGINT)
        rc_first, out_first, err_first = first.finish()
    # the first bench either never saw the second (refused before its nodes started) or names it too
    assert rc_first == 0 or 'another bench is publishing on /bench' in err_first, out_first + err_first


# ----------------------------------------------------------------------------- setpoints and watchdog

def test_bad_setpoints_are_refused_and_the_watchdog_ramps_the_loaded_drive_down(context, tmp_path):
    collector = Collector(context)
    brake_pub = collector.node.create_publisher(Float64, 'brake/setpoint_nm', DEFAULT_QOS)
    procs = Procs(str(tmp_path))
    common = ['use_sim_time:=true']
    try:
        procs.start('servo_drive', 'servo_drive', common + ['setpoint_rpm:=300.0', 'watchdog_timeout_s:=1.0'])
        procs.start('brake', 'brake', common + ['setpoint_nm:=15.0'])
        # refused before block 0 (the bench time of a refusal in a run depends on the machine's load;
        # that refusals do not feed the watchdog is test_actuators' business)
        collector.refuse_before_start(procs, {collector.setpoint_pub: [float('nan'), -50.0, 5000.0],
                                              brake_pub: [float('nan'), -1.0, 1000.0]},
                                      {'drive/status': 3, 'brake/status': 3})
        procs.start('gear_pair', 'gear_pair', common + [
            'speed_up:=1.0', 'duration_s:=3.0', "start_subscribers:=['truth/plant=3']"])
        assert collector.spin_until(lambda: collector.last_seq('drive/block') >= 280, 60.0, procs)
        collector.spin_until(lambda: False, 0.2)
    finally:
        exits = procs.stop(lambda name: signal.SIGTERM)
        collector.close()
    assert all(exited_cleanly(n, code, log) for n, (code, log) in exits.items()), exits
    drive = collector.status['drive/status']
    brake = collector.status['brake/status']
    drive_msgs = [m.status[0].message for m in drive]
    brake_msgs = [m.status[0].message for m in brake]
    for text in ('setpoint nan rpm refused', 'setpoint -50.0 rpm refused', 'setpoint 5000 rpm refused'):
        assert any(text in m for m in drive_msgs) and text in exits['servo_drive'][1], (text, drive_msgs)
    for text in ('torque setpoint nan N m refused', 'torque setpoint -1.0 N m refused',
                 'torque setpoint 1000.0 N m refused'):
        assert any(text in m for m in brake_msgs) and text in exits['brake'][1], (text, brake_msgs)
    assert all(m.status[0].level == DiagnosticStatus.WARN and '1000.0 N m refused' in m.status[0].message
               for m in brake[3:])                             # the last refusal stays shown
    refused = [m for m in drive if 'refused' in m.status[0].message]
    assert all(status_values(m)['setpoint[rpm]'] == '300.0' for m in refused)    # the old setpoint stays
    speeds = {b.seq: b.channel('motor_speed[rpm]')[0] / 5.0 for b in collector.blocks['drive/block']}
    torques = {b.seq: b.channel('brake_torque[N*m]')[0] for b in collector.blocks['brake/block']}
    # running near 300 rpm while the brake soft-starts towards 15 N m (the speed loop droops a few %)
    loaded = [s for s in range(90, 100) if s in speeds and s in torques]      # 0.90-0.99 s
    assert loaded and all(speeds[s] == pytest.approx(300.0, rel=0.05) and torques[s] > 12.0 for s in loaded)
    tripped = [m for m in drive if status_values(m)['state'] == 'watchdog']
    assert tripped and tripped[0].status[0].level == DiagnosticStatus.ERROR
    t_trip = tripped[0].header.stamp.sec + tripped[0].header.stamp.nanosec * 1e-9
    assert t_trip == pytest.approx(1.0, abs=0.03)             # the parameter setpoint, fed at block 0
    assert max(speeds[s] for s in speeds if s > 250) < 5.0    # ramped down to standstill under load
    drive_off = {b.seq: b.channel('drive_enabled[-]')[0] for b in collector.blocks['drive/block']}
    assert drive_off[max(drive_off)] == 0.0                   # the drive output is off at standstill
    assert torques[max(torques)] == pytest.approx(15.0, rel=0.05)   # the brake holds its setpoint


# ----------------------------------------------------------------------------- an actuator dies (ros2 launch)

def _pinion_rpm(block):
    return block.channel('pinion_speed[rad/s]').mean() * 30.0 / math.pi


def test_without_drive_commands_the_real_time_plant_coasts_against_the_brake_and_says_so(context, tmp_path):
    """Run by hand or by `ros2 launch` (which keeps the other nodes running), a dead drive leaves
    the plant without commands: after 50 scans (0.5 s) its output is off and gear_pair/status is ERROR."""
    collector = Collector(context)
    procs = Procs(str(tmp_path))
    try:
        procs.start('servo_drive', 'servo_drive', ['setpoint_rpm:=300.0', 'watchdog_timeout_s:=60.0'])
        procs.start('brake', 'brake', ['setpoint_nm:=10.0'])
        procs.start('gear_pair', 'gear_pair', ["start_subscribers:=['truth/plant=3']"])
        assert collector.spin_until(lambda: collector.last_seq('truth/plant') > 150, 60.0, procs)
        procs.procs['servo_drive'].kill()
        procs.procs['servo_drive'].wait(10)
        del procs.procs['servo_drive']
        killed_seq = collector.last_seq('truth/plant')
        assert collector.spin_until(lambda: any(
            m.status[0].level == DiagnosticStatus.ERROR for m in collector.status['gear_pair/status']), 10.0)
        # coasting down against the brake: wait for the pinion to fall below half its speed
        assert collector.spin_until(lambda: _pinion_rpm(collector.blocks['truth/plant'][-1]) < 150.0, 30.0)
    finally:
        exits = procs.stop(lambda name: signal.SIGTERM)
        collector.close()
    assert all(exited_cleanly(n, code, log) for n, (code, log) in exits.items()), exits
    # the drive's loss is an ERROR naming it; on a loaded machine the brake's commands were once
    # late for 1 s at the same moment, and the same message named that too (brake released)
    errors = [m.status[0].message for m in collector.status['gear_pair/status']
              if m.status[0].level == DiagnosticStatus.ERROR]
    assert any('no drive command since block' in e and 'the pinion coasts' in e for e in errors), errors
    speed = {b.seq: _pinion_rpm(b) for b in collector.blocks['truth/plant']}
    assert speed[killed_seq - 20] == pytest.approx(300.0, rel=0.05)
    assert speed[max(speed)] < 0.5 * speed[killed_seq - 20]      # coasting down against the brake
    assert 'no drive command for' in exits['gear_pair'][1]        # logged once, as an error
