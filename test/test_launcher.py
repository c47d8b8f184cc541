"""Launcher (gear_bench.launcher.Bench, `gear-bench up`) with the real node processes."""
import os
import random
import subprocess
import sys
import warnings

import pytest
import yaml

from gear_bench import launcher
from gear_bench.launcher import Bench, BenchError
from gear_bench.node_support.common import UNNAMED_PUBLISHER
from gear_model.bench.actuators import PLC_IO_DELAY_SCANS

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MEASURED_BLOCKS = ('/bench/daq/encoders', '/bench/daq/torque', '/bench/daq/accel', '/bench/drive/block',
                   '/bench/brake/block')


@pytest.fixture(autouse=True)
def ros_domain(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(random.randint(100, 200)))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def test_config_scenario_and_speed_up_resolution():
    assert launcher.config_dir() == os.path.join(REPO, 'config')
    assert launcher.scenario_path('paper') == os.path.join(REPO, 'config', 'scenarios', 'paper.yaml')
    with pytest.raises(BenchError, match=r"'nope' not found.*available: .*paper"):
        launcher.scenario_path('nope')
    assert launcher.parse_speed_up(None) is None
    assert launcher.parse_speed_up('max') == 0.0 and launcher.parse_speed_up('0') == 0.0
    assert launcher.parse_speed_up('10') == 10.0
    for bad in ('-1', 'fast', 'nan'):
        with pytest.raises(BenchError, match='speed-up'):
            launcher.parse_speed_up(bad)


def test_commands_carry_params_file_namespace_and_run_overrides(tmp_path):
    bench = Bench(scenario='paper', duration_s=2.0, record=str(tmp_path / 'bag'), speed_up='max',
                  with_truth=True, namespace='/rig')
    gp = bench.command('gear_pair')
    assert gp[:3] == [sys.executable, '-m', 'gear_bench.nodes.gear_pair']
    assert gp[gp.index('--params-file') + 1] == os.path.join(REPO, 'config', 'bench.yaml')
    for arg in ('__ns:=/rig', 'use_sim_time:=true', 'speed_up:=0.0', 'duration_s:=2.0',
                'scenario:=' + os.path.join(REPO, 'config', 'scenarios', 'paper.yaml'),
                # /clock: the 7 suite nodes, the recorder and the launcher's sequencer on bench time
                "start_subscribers:=['truth/plant=6','/clock=9','gear_pair/status=1','daq/encoders=2',"
                "'daq/accel=2','daq/torque=2']"):
        assert arg in gp, arg
    assert not any('/clock=' in a for a in Bench(record='b').command('gear_pair'))    # real time
    rec = bench.command('recorder')
    assert 'bag_path:=%s' % (tmp_path / 'bag') in rec and 'record_truth:=true' in rec
    assert 'scenario:=' + bench.scenario_path in bench.command('servo_drive')
    assert not any(a.startswith('scenario:=') for a in Bench(setpoints='topic').command('brake'))
    external = Bench(setpoints='external')
    assert not any(a.startswith('scenario:=') for n in ('brake', 'servo_drive') for a in external.command(n))
    assert any(a.startswith('scenario:=') for a in external.command('gear_pair'))
    assert external.duration_s == float('inf') and Bench(setpoints='external', duration_s=3).duration_s == 3
    with pytest.raises(BenchError, match="setpoints 'plc'"):
        Bench(setpoints='plc')
    assert not any(a.startswith('use_sim_time') for a in Bench().command('encoders'))
    assert "start_subscribers:=['truth/plant=2']" in Bench(nodes=['servo_drive', 'brake']).command('gear_pair')
    with_predictor = Bench(record='b', predictor=os.path.join(REPO, 'config', 'models', 'paper.yaml'))
    assert any("'daq/torque=3'" in a for a in with_predictor.command('gear_pair'))   # + the predictor
    model = os.path.join(REPO, 'config', 'models', 'paper.yaml')
    pred = Bench(namespace='/rig', predictor=model)
    cmd = pred.command('predictor')
    assert cmd[2] == 'gear_bench.nodes.gear_pair' and '__ns:=/rig_predictor' in cmd
    assert 'mode:=predictor' in cmd and 'model:=' + model in cmd and 'measured_namespace:=/rig' in cmd
    assert 'predictor_namespace:=/rig_predictor' in pred.command('analyzer')
    with pytest.raises(BenchError, match='no such model'):
        Bench(predictor='nope.yaml')
    with pytest.raises(BenchError, match='--with-truth needs --record'):
        Bench(with_truth=True)
    with pytest.raises(BenchError, match="node 'plc' is not in the suite"):
        Bench(nodes=['plc'])


def test_ros2_run_with_the_params_file_gets_the_launch_files_start_gates():
    """`ros2 run gear_bench gear_pair --ros-args --params-file config/bench.yaml` gates its start as the
    launch file and `gear-bench up` do (the suite's start_gates), and so does the parameter's default."""
    from gear_bench.launcher import SUITE, start_gates
    from gear_bench.nodes.gear_pair import PARAMETERS
    with open(os.path.join(REPO, 'config', 'bench.yaml')) as f:
        params = yaml.safe_load(f)['/**/gear_pair']['ros__parameters']
    assert params['start_subscribers'] == start_gates(SUITE)
    (spec,) = [p for p in PARAMETERS if p.name == 'start_subscribers']
    assert spec.default == start_gates(SUITE)


def test_failing_node_is_reported_with_its_error(tmp_path):
    bench = Bench(nodes=[], record=str(tmp_path / 'bag'), overrides={'recorder': {'storage': 'tape'}},
                  log_dir=str(tmp_path))
    with pytest.raises(BenchError) as err:
        bench.start()
    msg = str(err.value)
    assert 'node recorder exited with code 2' in msg and "'storage'" in msg and "'tape'" in msg
    assert bench.stop() == {'recorder': 2}


def test_bench_lockstep_topic_setpoints_clean_stop_and_every_block_recorded(tmp_path):
    """Whole suite in /clock lockstep as fast as possible, setpoints='topic', with a predictor: the
    launcher's sequencer publishes the scenario's setpoints every 0.1 s of bench time (drive watchdog
    1 s) and the pinion reaches 600 rpm; every node exits 0 on stop; the recorder (stopped last) has
    every block and every 50 Hz typed message; the predictor predicted every measured block."""
    import numpy as np
    from gear_bench.bags.reader import read_bag
    bag = str(tmp_path / 'bag')
    with Bench(scenario='paper', duration_s=2.5, record=bag, speed_up='max', setpoints='topic',
               log_dir=str(tmp_path), predictor=os.path.join(REPO, 'config', 'models', 'paper.yaml')) as bench:
        bench.wait(timeout_s=120)
        assert bench.bench_time_s >= 2.5
        assert bench.predicted_blocks == 250      # one prediction per measured block
    codes = bench.returncodes
    assert set(codes) == set(launcher.SUITE) | {'recorder', 'predictor'}
    assert not bench.failures(), bench.failures()
    for warning in bench.teardown_deadlines():
        warnings.warn(warning)
    counts = bench.recorder_counts()
    for topic in MEASURED_BLOCKS:   # gear_pair stops at 2.5 s: 250 blocks of 10 ms, first to last
        # commands computed from block k are for block k + PLC_IO_DELAY_SCANS
        first = PLC_IO_DELAY_SCANS if topic.endswith(('drive/block', 'brake/block')) else 0
        assert counts[topic]['missing_blocks'] == 0, topic
        assert counts[topic]['first_seq'] == first, (topic, counts[topic])
        assert counts[topic]['received'] == 250, (topic, counts[topic])
    for topic in ('/bench/joint_states', '/bench/input_wrench', '/bench/output_wrench', '/bench/imu'):
        assert counts[topic]['received'] == 125, (topic, counts[topic])    # 50 Hz from the first
    for topic in ('drive/status', 'brake/status', 'gear_pair/status'):
        assert counts['/bench/' + topic]['received'] >= 1, topic
    assert {'/bench/' + t for t in launcher.MEASURED_TOPICS['analyzer']} <= set(counts)   # subscribed
    assert not any(c['truth'] for c in counts.values())
    assert bench.recording_problems() == []
    # one for bench time 0 before block 0, then one per 0.1 s of /clock: 26 (measured also with two
    # busy loops on the 2 cores); a /clock the sequencer takes late may be dropped (keep-last 10)
    assert counts['/bench/drive/setpoint_rpm']['received'] >= 20
    assert counts['/bench/brake/setpoint_nm']['received'] >= 20
    data = read_bag(bag)
    # the sensor nodes' parameters, latched, are in the bag: the bench's own measurement chain
    assert counts['/bench/daq/sensor_parameters']['received'] == 3
    assert set(data.sensor_parameters) == {'encoders', 'torque_meters', 'accelerometer'}
    assert data.sensor_parameters['accelerometer']['loa_path_gain'] == 0.1        # config/bench.yaml
    enc = data.topics['/bench/daq/encoders']

    def mean_rpm(start_s, end_s):
        t_s = (enc.time_ns - enc.time_ns[0]) * 1e-9
        span = (t_s >= start_s) & (t_s < end_s)
        return np.polyfit(t_s[span], enc.channel('pinion_angle')[span], 1)[0] * 60 / (2 * np.pi)
    # the drive has its setpoint from block 0: the 600 rpm/s ramp from 0.02 s (the PLC's I/O delay)
    # gives 63 rpm over the first 0.25 s (8 rpm had it come 0.1 s late; 0 in CI on 2026-12-24, when
    # the sequencer's first setpoint came at 1.35 s of bench time)
    assert 40.0 < mean_rpm(0.0, 0.25) < 90.0
    assert abs(mean_rpm(2.2, 2.5) - 600.0) < 15.0


def test_recording_problems_name_gaps_and_a_late_first_block(tmp_path):
    from gear_bench.bags import recording
    bag = tmp_path / 'bag'
    bench = Bench(record=str(bag), nodes=['encoders', 'servo_drive'])
    bag.mkdir()
    recording.write_sidecar(str(bag), {'topics': {
        '/bench/daq/encoders': {'received': 90, 'missing_blocks': 3, 'first_seq': 7, 'truth': False},
        '/bench/drive/block': {'received': 100, 'missing_blocks': 0, 'first_seq': PLC_IO_DELAY_SCANS,
                               'truth': False}}})
    assert bench.recording_problems() == ['/bench/daq/encoders: 3 missing blocks',
                                          '/bench/daq/encoders: first recorded block 7, expected 0']


def test_gear_bench_up_duration_3_end_to_end(tmp_path):
    bag = str(tmp_path / 'up_bag')
    out = subprocess.run([sys.executable, '-m', 'gear_bench.cli', 'up', '--duration', '3', '--record', bag],
                         cwd=REPO, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'stopped cleanly' in out.stdout
    from gear_bench.bags.reader import read_bag
    data = read_bag(bag)
    enc = data.topics['/bench/daq/encoders']
    assert enc.time_ns[-1] - enc.time_ns[0] >= 2.5e9


@pytest.mark.parametrize('step, message', [
    ('{pinion_speed_rpm: 5000.0, input_torque_nm: 5.0, duration_s: 1.0}',
     r'operating_points\[0\] \(5000 rpm, 5 N m\): the bench would refuse it at 5000 rpm: setpoint 5000 rpm refused: '
     r'above 800 rpm'),
    ('{pinion_speed_rpm: 600.0, input_torque_nm: 150.0, duration_s: 1.0}',
     r'operating_points\[0\] \(600 rpm, 150 N m\): the bench would refuse it at 600 rpm: torque setpoint 264.* N m refused: valid \[0, 200\] N m'),
    ('{pinion_speed_rpm: 600.0, input_torque_nm: 50.0, duration_s: 1.0}',
     r'the plant model cannot run it at 600 rpm: input_torque_nm = 50.0 is invalid: the real contact ratio reaches 2.06'),
])
def test_a_program_step_the_bench_cannot_run_is_refused_before_any_node_starts(tmp_path, step, message):
    path = tmp_path / 'scenario.yaml'
    path.write_text('scenario:\n  description: t\n  plant: {model: %s}\n  operating_points:\n    - %s\n'
                    % (os.path.join(REPO, 'config', 'models', 'paper.yaml'), step))
    with pytest.raises(BenchError, match=message):
        Bench(scenario=str(path))
    path.write_text(path.read_text().replace('paper.yaml', 'no_such.yaml'))
    with pytest.raises(ValueError, match="scenario.plant.model = .*no_such.yaml' is invalid: path of an existing "
                                         "model YAML"):
        Bench(scenario=str(path))


def _statuses(bag, topic):
    """{key: value} of every status of ``topic`` in a bag, in log order."""
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out = []
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as r:
        for conn, _, raw in r.messages(connections=[c for c in r.connections if c.topic == topic]):
            out.append({kv.key: kv.value for kv in r.deserialize(raw, conn.msgtype).status[0].values})
    return out


def test_external_setpoints_a_controller_of_ones_own_drives_the_bench_and_the_bag_says_who(tmp_path):
    """`gear-bench up --setpoints external` with docs/examples/external_controller.py in its own process:
    the drive follows its 300 then 500 rpm (ramps apply), the brake its 10 N m; the bag holds the setpoint
    topics and the drive's and the brake's statuses name the controller node as their setpoint source."""
    bag = str(tmp_path / 'bag')
    up = subprocess.Popen([sys.executable, '-m', 'gear_bench.cli', 'up', '--setpoints', 'external', '--duration', '8',
                           '--record', bag, '--log-dir', str(tmp_path / 'logs')],
                          cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in up.stdout:
            if line.startswith('started: '):
                break
            assert 'setpoints from any node' in line or not line.startswith('gear-bench up: scenario'), line
        controller = subprocess.run([sys.executable, os.path.join(REPO, 'docs', 'examples', 'external_controller.py'),
                                     '--profile', '0:300:10,2.5:500:10', '--duration', '5'],
                                    cwd=REPO, capture_output=True, text=True, timeout=60)
        assert controller.returncode == 0, controller.stderr
        out, err = up.communicate(timeout=120)
    finally:
        if up.poll() is None:
            up.kill()
    assert up.returncode == 0, out + err
    drive = [s for s in _statuses(bag, '/bench/drive/status') if s.get('setpoint_source') == 'topic']
    # The first statuses may come before discovery has the controller's node name: listed as unnamed.
    commanded = [s['setpoint_publishers'] for s in drive if float(s['setpoint[rpm]']) > 0]
    assert commanded and set(commanded) <= {'/bench/external_controller', UNNAMED_PUBLISHER}, set(commanded)
    assert commanded.count('/bench/external_controller') >= len(commanded) - 2, commanded
    for rpm in (300.0, 500.0):
        speeds = [float(s['input_speed[rpm]']) for s in drive if float(s['setpoint[rpm]']) == rpm and 'input_speed[rpm]' in s]
        assert speeds and abs(max(speeds) - rpm) < 0.02 * rpm, (rpm, speeds)
    brake = _statuses(bag, '/bench/brake/status')
    assert any(s['setpoint_publishers'] == '/bench/external_controller' and float(s['setpoint[N*m]']) == 10.0
               for s in brake), brake[-3:]
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
    assert counts.get('/bench/drive/setpoint_rpm', 0) > 20 and counts.get('/bench/brake/setpoint_nm', 0) > 20, counts
