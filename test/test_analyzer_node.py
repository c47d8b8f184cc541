"""analyzer node as a real process, fed by a test publisher of measured blocks (real time)."""
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402

from gear_bench.node_support.common import EXIT_PARAMETER_ERROR  # noqa: E402
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, block_to_msg  # noqa: E402
from test_nodes import exited_cleanly  # noqa: E402

FS, N = 50_000, 500
Z1, Z2 = 21, 37
RB1, RB2 = 0.0315 * np.cos(np.radians(20)), 0.0555 * np.cos(np.radians(20))
COUNT = 2 * np.pi / 14400
MEAN_DTE, MESH_DTE, PRED_OFFSET = 3e-5, 4e-6, 1e-6


def measured_signals(duration_s):
    """Quantized encoder angles with a known DTE, a 210 Hz acceleration, the exact DTE and angles."""
    t = np.arange(int(duration_s * FS)) / FS
    th1 = 20 * np.pi * t + 0.3
    dte = MEAN_DTE + MESH_DTE * np.cos(Z1 * th1)
    th2 = (RB1 * th1 - dte) / RB2
    q1, q2 = np.floor(th1 / COUNT), np.floor(th2 / COUNT)
    enc = np.column_stack([q1, q2, q1 * COUNT, q2 * COUNT])
    acc = np.column_stack([2.0 * np.sin(Z1 * th1), np.zeros_like(t)])
    return enc, acc, dte, th1, th2


def start_analyzer(*params):
    cmd = [sys.executable, '-m', 'gear_bench.nodes.analyzer', '--ros-args', '-r', '__ns:=/bench']
    for p in params:
        cmd += ['-p', p]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_bad_parameter_fails_at_start_naming_it():
    proc = start_analyzer('publish_period_blocks:=0')
    _, err = proc.communicate(timeout=30)
    assert exited_cleanly('analyzer', proc.returncode, err, EXIT_PARAMETER_ERROR), (proc.returncode, err)
    assert "parameter 'publish_period_blocks' = 0" in err and 'Traceback' not in err


def in_order(k, stream):
    """Transit without faults: block ``k`` of every stream is delivered at step ``k``."""
    return [k]


def run_analyzer(duration_s, pace, base_ns=None, transit=in_order, extra=()):
    """Start an analyzer process, feed it ``duration_s`` of measured and predicted blocks at
    ``pace`` x real time; return (metric messages with their receive time, dte_rms_m values,
    accel spectra, exit code, stderr). ``base_ns`` None: the DAQ time base is the node clock.
    ``transit(k, stream)`` lists the blocks of ``stream`` ('enc', 'acc', 'tq', 'pred') published at
    step ``k`` (faults in transit: [] drops, [k, k] repeats, a later step delays)."""
    proc = start_analyzer('predictor_namespace:=/pred', 'window_s:=1.0', *extra)
    rclpy.init()
    node = rclpy.create_node('analyzer_feeder', namespace='/bench')
    try:
        pubs = {name: node.create_publisher(Float64MultiArray, topic, BLOCK_QOS) for name, topic in
                (('enc', 'daq/encoders'), ('acc', 'daq/accel'), ('tq', 'daq/torque'), ('pred', '/pred/predicted'))}
        received, spectra = [], []
        topics = {'dte_rms_m': [], 'condition_indicators': [], 'condition_indicators/accel_pinion/fm0': []}
        metrics_sub = node.create_subscription(DiagnosticArray, 'analysis/metrics',
                                               lambda m: received.append((time.monotonic(), m)), DEFAULT_QOS)
        for name, kind in (('dte_rms_m', Float64), ('condition_indicators', DiagnosticArray),
                           ('condition_indicators/accel_pinion/fm0', Float64)):
            node.create_subscription(kind, 'analysis/' + name, topics[name].append, DEFAULT_QOS)
        node.create_subscription(Float64MultiArray, 'analysis/accel_spectrum', spectra.append, DEFAULT_QOS)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        deadline = time.monotonic() + 20
        while any(p.get_subscription_count() < 1 for p in pubs.values()) or metrics_sub.get_publisher_count() < 1:
            assert time.monotonic() < deadline, 'analyzer did not come up: ' + (proc.stderr.read()
                                                                                if proc.poll() is not None else '')
            time.sleep(0.05)
        enc, acc, dte, th1, th2 = measured_signals(duration_s)
        torque = np.tile([5.0, 8.8, 600.0, 340.5], (N, 1))
        start = time.monotonic()
        # DAQ time base: contiguous blocks, the newest sample of block k acquired when it is published
        if base_ns is None:
            base_ns = node.get_clock().now().nanoseconds - (N - 1) * (10**9 // FS)
        for k in range(enc.shape[0] // N):
            target = start + k * N / FS / pace
            time.sleep(max(0.0, target - time.monotonic()))
            for j in transit(k, 'enc'):
                t0, s = base_ns + j * N * (10**9 // FS), slice(j * N, (j + 1) * N)
                pubs['enc'].publish(block_to_msg(t0, FS, j, ('pinion_counts[count]', 'wheel_counts[count]',
                                                             'pinion_angle[rad]', 'wheel_angle[rad]'), enc[s]))
            for j in transit(k, 'acc'):
                t0, s = base_ns + j * N * (10**9 // FS), slice(j * N, (j + 1) * N)
                pubs['acc'].publish(block_to_msg(t0, FS, j, ('accel_loa[m/s^2]', 'accel_x[m/s^2]'), acc[s]))
            for j in transit(k, 'tq'):
                t0 = base_ns + j * N * (10**9 // FS)
                pubs['tq'].publish(block_to_msg(t0, FS, j, ('input_torque[N*m]', 'output_torque[N*m]',
                                                            'input_speed[rpm]', 'output_speed[rpm]'), torque))
            for j in transit(k, 'pred'):
                t0, s = base_ns + j * N * (10**9 // FS), slice(j * N, (j + 1) * N)
                pubs['pred'].publish(block_to_msg(t0, FS, j, ('pinion_angle[rad]', 'wheel_angle[rad]', 'dte[m]'),
                                                  np.column_stack([th1[s], th2[s], dte[s] + PRED_OFFSET])))
        # until the update of the last block is in (its newest sample), at most 30 s
        last_ns = str(base_ns + (enc.shape[0] - 1) * (10**9 // FS))
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not any(
                kv.key == 'newest_sample_ns' and kv.value == last_ns for _, m in list(received)
                for kv in m.status[0].values):
            time.sleep(0.05)
        executor.shutdown()
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    return received, topics, spectra, proc.returncode, err


def metric_updates(received):
    """The metric updates among ``received`` (analysis/metrics also carries the stale-input reports
    of a real-time run, which a loaded machine may cause by delaying one of the feeder's streams)."""
    return [(t, m) for t, m in received if not any(kv.key == 'stale_inputs' for kv in m.status[0].values)]


@pytest.fixture(scope='module')
def analyzer_run():
    """One real-time run of 3 s, shared by the tests of its metrics and its indicators."""
    return run_analyzer(3.0, pace=1.0)


def test_live_metrics_rate_latency_and_values(analyzer_run):
    received, topics, spectra, code, err = analyzer_run
    received = metric_updates(received)
    assert exited_cleanly('analyzer', code, err), err
    assert 'Traceback' not in err
    # 3 s of blocks every 25 blocks: 12 updates at 4 Hz (>= 2 Hz required)
    assert len(received) >= 10, err
    times = np.array([t for t, _ in received])
    rate_hz = (len(times) - 1) / (times[-1] - times[0])
    assert rate_hz >= 2.0
    values = [{kv.key: float(kv.value) for kv in m.status[0].values if kv.key != 'residual_summary'}
              for _, m in received]
    words = [kv.value for kv in received[-1][1].status[0].values if kv.key == 'residual_summary']
    print('analyzer: %d metric updates at %.2f Hz, latency [ms] %s' % (
        len(values), rate_hz, ' '.join('%.0f' % (1e3 * v['latency_s']) for v in values)))
    assert max(v['latency_s'] for v in values) <= 0.2
    last = values[-1]
    assert last['window_s'] == pytest.approx(1.0)
    assert last['dte_mean_m'] == pytest.approx(MEAN_DTE, abs=1e-6)
    assert last['dte_rms_m'] == pytest.approx(MESH_DTE / np.sqrt(2), rel=0.25)
    assert last['mesh_frequency_hz'] == pytest.approx(210.0, abs=1.0)
    assert last['mesh_frequency_from_encoder_hz'] == pytest.approx(210.0, abs=0.5)
    assert last['dominant_mesh_harmonic'] == 1
    assert last['accel_rms_m_s2'] == pytest.approx(np.sqrt(2), rel=0.02)
    assert last['residual_mean_m'] == pytest.approx(-PRED_OFFSET, abs=2e-7)
    assert last['residual_rms_m'] < 3e-7 and words[0].startswith("the residual's energy")
    assert last['dropped_blocks'] == 0 and last['input_torque_nm'] == 5.0
    # the indicators' own CPU count: measured (not NaN) after their first update, a share of one core
    assert 0.0 < last['indicators_cpu_percent_of_core'] < 100.0
    assert topics['dte_rms_m'] and topics['dte_rms_m'][-1].data == pytest.approx(last['dte_rms_m'])
    label = spectra[-1].layout.dim[0].label
    assert label.startswith('frequency|f0_hz=0|df_hz=')
    df = float(label.split('df_hz=')[1].split('|')[0])
    amp = np.asarray(spectra[-1].data)
    assert np.argmax(amp) * df == pytest.approx(210.0, abs=1.5)
    assert spectra[-1].layout.dim[1].label == 'channel|amplitude[m/s^2]'


def test_live_condition_indicators(analyzer_run):
    """analysis/condition_indicators: one status per TSA; a pure mesh tone's FM0 is 2, its sidebands nil."""
    _, topics, _, _, _ = analyzer_run
    # 3 s of blocks, every 100 blocks: 3 updates (1 Hz), each over the 1 s window
    assert len(topics['condition_indicators']) >= 2
    last = topics['condition_indicators'][-1]
    names = [st.name.rsplit('/', 1)[-1] for st in last.status]
    assert names == ['dte_pinion', 'dte_wheel', 'accel_pinion', 'accel_wheel']
    values = {st.name.rsplit('/', 1)[-1]: {kv.key: float(kv.value) for kv in st.values} for st in last.status}
    assert set(values['dte_pinion']) == {'fm0', 'fm4', 'na4', 'm6a', 'm8a', 'energy_ratio', 'sideband_level_factor',
                                         'sideband_index_m', 'residual_variance_m2'}
    assert 'sideband_index_m_s2' in values['accel_pinion']
    assert values['accel_pinion']['fm0'] == pytest.approx(2.0, rel=0.02)     # 2 sin(z1 theta1) alone
    assert values['accel_pinion']['sideband_index_m_s2'] < 1e-3
    assert values['dte_pinion']['fm0'] == pytest.approx(2.0, rel=0.1)        # the mesh tone and count noise
    assert topics['condition_indicators/accel_pinion/fm0'][-1].data == pytest.approx(values['accel_pinion']['fm0'])


def test_metrics_depend_on_the_data_only_not_on_the_pace():
    """The lockstep promise: the same blocks at 1x and 4x give the same numbers to the last digit.

    The updates skipped to keep up with a fast pace (``min_update_interval_s``, a wall-clock rule
    whose outcome depends on the machine's load) are switched off: every update is published at
    both paces and compared."""
    def by_sample(pace):
        received, _, _, code, err = run_analyzer(2.0, pace, base_ns=10**12, extra=('min_update_interval_s:=0.0',))
        assert exited_cleanly('analyzer', code, err), err
        out = {}
        for _, msg in metric_updates(received):
            kv = {k.key: k.value for k in msg.status[0].values}
            out[kv['newest_sample_ns']] = {k: v for k, v in kv.items()
                                         if k not in ('latency_s', 'skipped_updates', 'indicators_cpu_percent_of_core')}
        return out

    slow, fast = by_sample(1.0), by_sample(4.0)
    common = sorted(set(slow) & set(fast))
    assert set(slow) == set(fast) and len(common) >= 7       # 2 s at one update per 25 blocks
    assert max(slow) == max(fast)      # the last update is never skipped for good
    for key in common:
        assert slow[key] == fast[key]


def final_metrics(received):
    """Values of the last regular metrics update (the ones with a DTE)."""
    regular = [m for _, m in received if any(kv.key == 'dte_rms_m' for kv in m.status[0].values)]
    return regular[-1].status[0], {kv.key: kv.value for kv in regular[-1].status[0].values}


def test_blocks_dropped_or_repeated_in_transit_are_counted():
    def transit(k, stream):
        if stream == 'acc' and k == 100:
            return []                    # lost in transit
        if stream == 'enc' and k == 150:
            return [k, k]                # delivered twice
        return [k]
    # a block missing from one stream is given up after the pairing wait (150 blocks in real time)
    received, _, _, code, err = run_analyzer(4.0, pace=1.0, transit=transit)
    assert exited_cleanly('analyzer', code, err), err
    status, values = final_metrics(received)
    assert int(values['dropped_blocks']) == 1 and int(values['ignored_blocks']) == 1, values
    assert status.level == DiagnosticStatus.WARN and '1 measured blocks dropped' in status.message


def test_a_stalled_input_is_named_and_nothing_is_lost_when_it_resumes():
    def transit(k, stream):              # the accelerometer stream stops for 0.5 s, then its backlog comes
        if stream != 'acc' or k < 100:
            return [k]
        return [] if k < 150 else (list(range(100, 151)) if k == 150 else [k])
    received, _, _, code, err = run_analyzer(2.5, pace=1.0, transit=transit)
    assert exited_cleanly('analyzer', code, err), err
    stale = [m.status[0] for _, m in received if any(kv.key == 'stale_inputs' for kv in m.status[0].values)]
    assert len(stale) == 1 and stale[0].level == DiagnosticStatus.WARN, [s.message for s in stale]
    assert 'stale input: no daq/accel block for seq 100' in stale[0].message
    assert 'daq/accel came again at seq 100' in err
    status, values = final_metrics(received)
    assert int(values['dropped_blocks']) == 0 and int(values['ignored_blocks']) == 0, values
    assert status.level == DiagnosticStatus.OK, status.message


def _stop_client_and_node(node, proc):
    """Tear down the test's rclpy client node, then SIGINT the node process; its stderr."""
    node.destroy_node()
    rclpy.shutdown()
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=20)[1]


def test_ros2_param_describe_shows_the_ranges_and_that_parameters_are_read_only():
    """What `ros2 param describe /bench/analyzer window_s publish_period_blocks` asks: the node's
    describe_parameters service, answered by the real process."""
    from rcl_interfaces.srv import DescribeParameters
    proc = start_analyzer()
    rclpy.init()
    node = rclpy.create_node('describer')
    try:
        client = node.create_client(DescribeParameters, '/bench/analyzer/describe_parameters')
        assert client.wait_for_service(timeout_sec=30), proc.stderr.read() if proc.poll() is not None else ''
        future = client.call_async(DescribeParameters.Request(names=['window_s', 'publish_period_blocks', 'gear_pair']))
        rclpy.spin_until_future_complete(node, future, timeout_sec=20)
        window, period, gear_pair = future.result().descriptors
    finally:
        err = _stop_client_and_node(node, proc)
    assert exited_cleanly('analyzer', proc.returncode, err), err
    assert window.read_only and period.read_only and gear_pair.read_only
    assert (window.floating_point_range[0].from_value, window.floating_point_range[0].to_value) == (0.05, 60.0)
    assert (period.integer_range[0].from_value, period.integer_range[0].to_value) == (1, 50)
    assert not gear_pair.floating_point_range and not gear_pair.integer_range
    assert 'in [0.05, 60]' in window.additional_constraints and '[s]' in window.description


def _metrics(**kw):
    m = {'pinion_frequency_hz': 10.0, 'mesh_frequency_hz': 210.0, 'mesh_frequency_from_encoder_hz': 210.0,
         'mesh_frequency_mismatch_pct': 0.0, 'mesh_frequency_tolerance_pct': 1.0, 'speed_change_pct': 0.0}
    m.update(kw)
    return m


def test_update_level_uses_the_speed_magnitude_and_flags_a_peak_off_the_mesh_frequency():
    from gear_bench.nodes.analyzer import _level
    from gear_bench.node_support.common import OK, WARN
    assert _level(_metrics()) == (OK, 'ok')
    level, text = _level(_metrics(pinion_frequency_hz=-3.04 / 60))      # a stopped bench creeping backward
    assert level == WARN and 'backward (-3.04 rpm)' in text
    level, text = _level(_metrics(pinion_frequency_hz=0.2 / 60))       # at rest: a state, not an alarm
    assert level == OK and 'not turning' in text
    level, text = _level(_metrics(pinion_frequency_hz=float('nan')))
    assert level == OK and 'not turning' in text
    # 143.6 Hz at 400 rpm (140 Hz from the encoders): another line, flagged
    level, text = _level(_metrics(pinion_frequency_hz=400 / 60 / 1, mesh_frequency_hz=143.6,
                                  mesh_frequency_from_encoder_hz=140.0, mesh_frequency_mismatch_pct=2.57))
    assert level == WARN and '143.6 Hz is +2.6 %' in text
    # while the speed still moves (a run-up, the start): the peak lags the encoders' mean, not judged
    assert _level(_metrics(mesh_frequency_hz=78.4, mesh_frequency_from_encoder_hz=72.3, mesh_frequency_mismatch_pct=8.5,
                           speed_change_pct=12.0))[0] == OK


def test_ros2_param_set_changes_the_drive_setpoint_and_ramp_through_the_interlocks():
    """What `ros2 param set /bench/servo_drive setpoint_rpm 300` asks the running node (its set_parameters
    service): a setpoint within the interlocks and a ramp rate in range are taken, a setpoint above the
    brake's speed, a ramp out of range and a read-only parameter refused with the reason."""
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    proc = subprocess.Popen([sys.executable, '-m', 'gear_bench.nodes.servo_drive', '--ros-args', '-r', '__ns:=/bench'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    node = rclpy.create_node('param_setter')

    def set_one(name, value):
        kind = ParameterType.PARAMETER_STRING if isinstance(value, str) else ParameterType.PARAMETER_DOUBLE
        msg = ParameterMsg(name=name, value=ParameterValue(type=kind, **(
            {'string_value': value} if isinstance(value, str) else {'double_value': float(value)})))
        future = client.call_async(SetParameters.Request(parameters=[msg]))
        rclpy.spin_until_future_complete(node, future, timeout_sec=20)
        return future.result().results[0]

    try:
        client = node.create_client(SetParameters, '/bench/servo_drive/set_parameters')
        assert client.wait_for_service(timeout_sec=30), proc.stderr.read() if proc.poll() is not None else ''
        results = {case: set_one(*case) for case in (('setpoint_rpm', 300.0), ('setpoint_rpm', 5000.0),
                                                     ('ramp_rate_rpm_per_s', 300.0), ('ramp_rate_rpm_per_s', 0.0),
                                                     ('scenario', 'x.yaml'))}
    finally:
        err = _stop_client_and_node(node, proc)
    assert exited_cleanly('servo_drive', proc.returncode, err), err
    assert results['setpoint_rpm', 300.0].successful and results['ramp_rate_rpm_per_s', 300.0].successful
    refused = results['setpoint_rpm', 5000.0]
    assert not refused.successful and 'above 800 rpm' in refused.reason, refused.reason
    assert not results['ramp_rate_rpm_per_s', 0.0].successful                 # below its range [1, 1e5]
    assert not results['scenario', 'x.yaml'].successful and 'read-only' in results['scenario', 'x.yaml'].reason
