"""Recorder node in a real process against a real full-rate block publisher process."""
import argparse
import glob
import json
import os
import random
import signal
import subprocess
import sys
import time

import pytest
import yaml

from gear_bench.bags import recording
from test_nodes import EXIT_PARAMETER_ERROR, exited_cleanly

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PUBLISHER = os.path.join(REPO, 'test', 'block_publisher.py')
RECORDER = 'import sys; from gear_bench.nodes.recorder import main; sys.exit(main())'
MEASURED = ['/bench/brake/block', '/bench/daq/accel', '/bench/daq/encoders', '/bench/daq/torque',
            '/bench/drive/block']


@pytest.fixture(scope='module')
def env():
    e = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(100, 200)),
             ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONPATH=REPO,
             AMENT_PREFIX_PATH=sys.prefix)
    return e


def start_recorder(env, bag, *params):
    args = [sys.executable, '-c', RECORDER, '--ros-args', '-r', '__ns:=/bench',
            '-p', 'bag_path:=%s' % bag]
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def publish(env, duration_s, wait_truth=False):
    """Run the block publisher; return {topic: published count}."""
    out = subprocess.run([sys.executable, PUBLISHER, '/bench', str(duration_s)]
                         + (['--wait-truth'] if wait_truth else []),
                         env=env, capture_output=True, text=True, timeout=duration_s + 40)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])['counts']


def wait_counted(bag, published, timeout_s=60.0):
    """Until the recorder's sidecar (rewritten at every flush) counts every published message."""
    deadline = time.monotonic() + timeout_s
    while True:
        topics = (recording.read_sidecar(bag) or {}).get('topics') or {}
        if all((topics.get(t) or {}).get('received', 0) >= n for t, n in published.items()):
            return
        assert time.monotonic() < deadline, (topics, published)
        time.sleep(0.05)


def wait_for_node(env, name, namespace='/bench', timeout_s=60.0):
    """Until node ``namespace/name`` is in the ROS graph (seen from a probe in ``env``'s domain)."""
    probe = ('import sys, time, rclpy\n'
             'rclpy.init(); n = rclpy.create_node("probe"); t = time.monotonic() + %r\n'
             'while (%r, %r) not in n.get_node_names_and_namespaces():\n'
             '    assert time.monotonic() < t, "node not seen"; time.sleep(0.05)\n' % (timeout_s, name, namespace))
    subprocess.run([sys.executable, '-c', probe], env=env, check=True, timeout=timeout_s + 30)


def stop(proc, sig=signal.SIGINT):
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=20)
    return proc.returncode, out


def read_rosbags(bag, decode=False):
    """{topic: [seq, ...]} and custom_data of a bag, read with rosbags."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_KILTED)
    seqs = {}
    with Reader(bag) as r:
        for conn, _, raw in r.messages():
            if conn.msgtype != 'std_msgs/msg/Float64MultiArray':
                continue                      # e.g. daq/sensor_parameters (std_msgs/String)
            m = ts.deserialize_cdr(raw, conn.msgtype)
            seqs.setdefault(conn.topic, []).append(int(m.layout.dim[0].label.rsplit('seq=', 1)[1]))
            if decode:
                assert m.data.size == m.layout.dim[0].size * m.layout.dim[1].size
    with open(os.path.join(bag, 'metadata.yaml')) as f:
        custom = yaml.safe_load(f)['rosbag2_bagfile_information']['custom_data']
    return seqs, custom


def read_mcap_ros2(bag):
    """{topic: [seq, ...]} decoded by the independent mcap + mcap-ros2-support reader."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    seqs = {}
    (path,) = glob.glob(os.path.join(bag, '*.mcap'))
    with open(path, 'rb') as f:
        for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert len(msg.data) == msg.layout.dim[0].size * msg.layout.dim[1].size
            seqs.setdefault(channel.topic, []).append(int(msg.layout.dim[0].label.rsplit('seq=', 1)[1]))
    return seqs


def test_counts_equal_published_over_10s_full_rate_with_truth_marked(env, tmp_path):
    bag = str(tmp_path / 'full')
    rec = start_recorder(env, bag, 'record_truth:=true')
    published = publish(env, 10.0, wait_truth=True)
    wait_counted(bag, published)
    rc, log = stop(rec)
    assert exited_cleanly('recorder', rc, log), log
    assert set(published) == set(MEASURED) | {'/bench/truth/plant'}
    assert all(n == 1000 for n in published.values()), published
    seqs, custom = read_rosbags(bag)
    assert {t: len(s) for t, s in seqs.items()} == published
    for t, s in seqs.items():
        assert s == list(range(1000)), t
    counts = json.loads(custom[recording.COUNTS_KEY])
    assert {t: c['received'] for t, c in counts.items()} == published
    assert all(c['missing_blocks'] == 0 for c in counts.values())
    assert custom[recording.TRUTH_KEY] == '/bench/truth/plant'
    assert recording.truth_topics(custom) == {'/bench/truth/plant'}
    assert '/bench/daq/encoders: 1000 messages, 0 missing blocks' in log
    assert {t: len(s) for t, s in read_mcap_ros2(bag).items()} == published


def test_truth_excluded_status_topic_counts_and_sigterm_close_sqlite3_metadata(env, tmp_path, monkeypatch):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):
        monkeypatch.setenv(k, env[k])
    bag = str(tmp_path / 'measured')
    rec = start_recorder(env, bag, 'status_period_s:=0.2', 'storage:=sqlite3')
    published = publish(env, 2.0)
    rclpy.init()
    try:
        node = rclpy.create_node('status_listener')
        got = []
        node.create_subscription(DiagnosticArray, '/bench/recorder/status', got.append, 10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not got:
            rclpy.spin_once(node, timeout_sec=0.1)
        node.destroy_node()
    finally:
        rclpy.shutdown()
    rc, log = stop(rec, signal.SIGTERM)
    assert exited_cleanly('recorder', rc, log), log
    assert got, 'no status on /bench/recorder/status'
    values = {kv.key: kv.value for kv in got[-1].status[0].values}
    for t in MEASURED:
        assert values[t + ' received[msg]'] == str(published[t])
        assert values[t + ' missing[block]'] == '0'
    meta = yaml.safe_load(open(os.path.join(bag, 'metadata.yaml')))['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'sqlite3'
    assert {t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']} \
        == {t: n for t, n in published.items() if t in MEASURED}     # truth/plant not recorded
    assert recording.read_sidecar(bag)['state'] == 'closed'
    seqs, custom = read_rosbags(bag, decode=True)
    assert sorted(seqs) == MEASURED
    assert all(s == list(range(published[t])) for t, s in seqs.items())
    assert custom[recording.TRUTH_KEY] == ''


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_loses_at_most_last_second_after_recovery(env, tmp_path, storage):
    from gear_bench.commands import bag_recover

    def cli(argv):   # the `gear-bench bag-recover` sub-command, parsed by its own add_arguments
        parser = argparse.ArgumentParser()
        bag_recover.add_arguments(parser)
        return bag_recover.run(parser.parse_args(argv[1:]))
    bag = str(tmp_path / ('killed_' + storage))
    rec = start_recorder(env, bag, 'storage:=' + storage)
    pub = subprocess.Popen([sys.executable, PUBLISHER, '/bench', '4.0'], env=env,
                           stdout=subprocess.PIPE, text=True)
    assert pub.stdout.readline().strip() == 'publishing'
    deadline = time.monotonic() + 30
    while ((recording.read_sidecar(bag) or {}).get('topics') or {}).get('/bench/daq/encoders', {}).get(
            'received', 0) < 200:                  # >= 2 s of blocks flushed
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert cli(['bag-recover', bag]) == 1         # refused: its recorder is alive
    killed_at = time.monotonic()
    rec.kill()                               # SIGKILL while blocks keep coming at full rate
    rec.communicate(timeout=10)
    result = json.loads(pub.communicate(timeout=30)[0].strip().splitlines()[-1])
    before_kill = sum(t < killed_at for t in result['publish_monotonic_s'])
    assert before_kill > 200
    assert not os.path.exists(os.path.join(bag, 'metadata.yaml'))
    assert cli(['bag-recover', bag]) == 0
    seqs, custom = read_rosbags(bag)
    assert sorted(seqs) == MEASURED
    for t, s in seqs.items():
        print('%s %s: %d of %d blocks published before SIGKILL recovered' % (storage, t, len(s), before_kill))
        assert s == list(range(len(s))), t          # complete from the start, no holes
        assert len(s) >= before_kill - 100, (t, len(s), before_kill)   # <= 1 s at 100 blocks/s
    assert 'gear_bench.recovered' in custom
    assert recording.read_sidecar(bag)['state'] == 'recovered'
    if storage == 'mcap':
        assert {t: len(s) for t, s in read_mcap_ros2(bag).items()} == {t: len(s) for t, s in seqs.items()}
    assert cli(['bag-recover', bag]) == 1      # closed now: refused without --force


def test_bad_parameter_exits_naming_it(env, tmp_path):
    out = subprocess.run([sys.executable, '-c', RECORDER, '--ros-args', '-p', 'storage:=tape'],
                         env=env, capture_output=True, text=True, timeout=30)
    assert exited_cleanly('recorder', out.returncode, out.stderr, EXIT_PARAMETER_ERROR), (out.returncode, out.stderr)
    assert "'storage'" in out.stderr and "'tape'" in out.stderr and 'mcap' in out.stderr


def test_configured_topic_list_records_only_those(env, tmp_path):
    bag = str(tmp_path / 'listed')
    rec = start_recorder(env, bag, "topics:=['/bench/daq/accel','/bench/truth/plant']", 'record_truth:=true')
    out = subprocess.run([sys.executable, PUBLISHER, '/bench', '1.0', '--wait=daq/accel,truth/plant'], env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    published = json.loads(out.stdout.strip().splitlines()[-1])['counts']
    rc, log = stop(rec)
    assert exited_cleanly('recorder', rc, log), log
    seqs, custom = read_rosbags(bag)
    assert {t: len(s) for t, s in seqs.items()} == {t: published[t] for t in ('/bench/daq/accel', '/bench/truth/plant')}
    assert custom[recording.TRUTH_KEY] == '/bench/truth/plant'


def test_a_second_sigint_during_shutdown_still_closes_cleanly(env, tmp_path):
    """ros2 launch forwards a second Ctrl-C while the nodes shut down: rc 0 and a closed bag, for the
    recorder and a node run by run_node (Python's finalization used to restore SIG_DFL: rc 130)."""
    bag = str(tmp_path / 'twice')
    rec = start_recorder(env, bag)
    publish(env, 2.0)
    node = subprocess.Popen([sys.executable, '-m', 'gear_bench.nodes.encoders', '--ros-args', '-r', '__ns:=/bench'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    wait_for_node(env, 'encoders')     # its signal handlers are set (idle: no plant publishes truth/plant)
    for delay in (0.15, 0.3):
        for proc in (rec, node):
            proc.send_signal(signal.SIGINT)
        time.sleep(delay)
    for proc in (rec, node):
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for name, proc in (('recorder', rec), ('encoders', node)):
        out, _ = proc.communicate(timeout=20)
        assert exited_cleanly(name, proc.returncode, out), (name, proc.returncode, out)
    seqs, custom = read_rosbags(bag)             # metadata.yaml written: the bag was closed
    assert seqs['/bench/daq/encoders'] == list(range(200))
    assert recording.read_sidecar(bag)['state'] == 'closed'


def test_blocks_dropped_or_repeated_in_transit_are_recorded_as_received_and_counted(env, tmp_path):
    bag = str(tmp_path / 'transit')
    rec = start_recorder(env, bag)
    out = subprocess.run([sys.executable, PUBLISHER, '/bench', '2.0', '--drop=50', '--repeat=80,81'], env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    published = json.loads(out.stdout.strip().splitlines()[-1])['counts']
    rc, log = stop(rec)
    assert exited_cleanly('recorder', rc, log), log
    seqs, custom = read_rosbags(bag)
    assert seqs['/bench/daq/accel'] == [k for k in range(200) if k != 50]
    assert seqs['/bench/daq/encoders'] == sorted(list(range(200)) + [80, 81])    # raw: every message kept
    counts = json.loads(custom[recording.COUNTS_KEY])
    assert counts['/bench/daq/accel']['missing_blocks'] == 1 and counts['/bench/daq/accel']['repeated_blocks'] == 0
    assert counts['/bench/daq/encoders']['repeated_blocks'] == 2
    assert counts['/bench/daq/encoders']['received'] == published['/bench/daq/encoders'] == 202
