"""Issue 3: a 10 s /clock lockstep run of the whole suite gives the same analyzer
metrics, to the last digit, at 1x and as fast as possible (same scenario, same seeds),
residual metrics against a live predictor included.

Both runs are real node processes started by the launcher and recorded by the
recorder; the metrics are read back from the bags (analysis/metrics is a
measured topic). Only the analyzer's wall-clock figures (latency, skipped
updates, the indicators' CPU share) may differ; faster than real time the analyzer skips some updates
(docs/analysis.md), so the updates present in both runs are compared, and the
last one must be in both.
"""
import os
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from gear_bench.launcher import Bench

DURATION_S = 10.0
PREDICTOR_MODEL = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                               'config', 'models', 'paper.yaml')
#: metrics that measure the wall clock, not the bench
PACE_DEPENDENT = ('latency_s', 'skipped_updates', 'indicators_cpu_percent_of_core')


def analyzer_metrics(bag):
    """``newest_sample_ns`` -> {key: value text} of every analysis/metrics message in ``bag``."""
    out = {}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        connections = [c for c in reader.connections if c.topic == '/bench/analysis/metrics']
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            values = {kv.key: kv.value for kv in msg.status[0].values}
            out[values['newest_sample_ns']] = {k: v for k, v in values.items() if k not in PACE_DEPENDENT}
    return out


def run_bench(tmp_path, speed_up):
    bag = str(tmp_path / ('bag_x%s' % speed_up))
    with Bench(scenario='hidden_runout', duration_s=DURATION_S, record=bag, speed_up=speed_up,
               log_dir=str(tmp_path / ('logs_x%s' % speed_up)), predictor=PREDICTOR_MODEL) as bench:
        bench.wait(timeout_s=240)
        assert bench.bench_time_s >= DURATION_S
    assert not bench.failures(), bench.failures()
    return analyzer_metrics(bag)


def test_ten_second_lockstep_run_gives_identical_analyzer_metrics_at_1x_and_max(tmp_path):
    real_time = run_bench(tmp_path, 1.0)
    fastest = run_bench(tmp_path, 'max')
    common = sorted(set(real_time) & set(fastest), key=int)
    assert len(common) >= 10, (len(real_time), len(fastest))
    assert max(real_time, key=int) == max(fastest, key=int)    # the run's last update is in both
    for newest_sample_ns in common:
        assert real_time[newest_sample_ns] == fastest[newest_sample_ns], newest_sample_ns
    last = real_time[max(common, key=int)]
    assert float(last['dte_rms_m']) > 0.0 and float(last['mesh_frequency_hz']) > 0.0
    # the residual against the paper model sees the hidden runout, from every prediction
    assert float(last['residual_rms_m']) > 0.0 and last['missing_predictions'] == '0'
    assert last['dropped_blocks'] == '0'
