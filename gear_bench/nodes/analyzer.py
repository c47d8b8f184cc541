"""analyzer node: live DTE, spectra and metrics from the measured bench topics.

Subscribes only to measured topics: ``daq/encoders``, ``daq/accel``,
``daq/torque`` (never ``truth/*``) and, when ``predictor_namespace`` is set,
``<predictor_namespace>/predicted`` (the model node in predictor mode); the
blocks of one seq are processed together, in seq order (docs/analysis.md).
Physics: :class:`gear_model.analysis.streaming.StreamingAnalyzer` (Eq. 32 on the line
of action, band-limited far below the encoder count order).

Publishes (relative to the namespace):

- ``analysis/dte`` block (``dte[m]``, t0_ns of the encoder block, its own seq):
  the encoder DTE ``rb1 theta1 - rb2 theta2`` per sample (counting bias removed).
- ``analysis/metrics`` (diagnostic_msgs/DiagnosticArray): every metric as
  ``key`` = ``name_unit`` -> value, incl. ``latency_s`` (node clock at publish
  minus acquisition time of the newest sample, same clock) and ``indicators_cpu_percent_of_core``
  (the condition indicators' thread CPU time per bench time so far [% of one core]).
- ``analysis/<metric>`` (std_msgs/Float64) for plotting: dte_rms_m, max_dte_m,
  dte_mean_m, accel_rms_m_s2, mesh_frequency_hz, latency_s, residual_rms_m, residual_mean_m
  (``residual_summary`` in the metrics says where the residual's energy is). The residual
  is synchronous, as ``gear-bench compare``: the per-shaft TSA of the measured DTE
  (bench encoders) minus that of the predicted DTE (on the predictor's angles).
- ``analysis/condition_indicators`` (DiagnosticArray), every ``indicator_period_blocks``: one
  status per TSA (``<node>/dte_pinion``, ``dte_wheel``, ``accel_pinion``, ``accel_wheel``: the
  signal and the shaft it is averaged on) with FM0, FM4, NA4, M6A, M8A, energy_ratio,
  sideband_level_factor (ratios [1]), sideband_index_<unit> and residual_variance_<unit^2>
  (:mod:`gear_model.analysis.condition_indicators`; NA4 against the mean residual variance of
  the updates so far); and ``analysis/condition_indicators/<tsa>/<indicator>`` (Float64) for
  plotting.
- ``analysis/dte_spectrum``, ``analysis/accel_spectrum`` (Float64MultiArray):
  amplitude per bin; ``dim[0].label = "frequency|f0_hz=0|df_hz=<df>|mesh_frequency_hz=<fm>"``
  (frequency axis; mesh-order axis = frequency / fm), ``dim[1].label = "channel|amplitude[<unit>]"``.

Metrics are computed every ``publish_period_blocks`` measured blocks, as soon
as the encoder and accelerometer blocks of that ``seq`` are both in: the
content depends on the data only (same numbers at any lockstep speed-up),
the publish rate is 100 Hz / ``publish_period_blocks`` in bench time. An
update due sooner than ``min_update_interval_s`` of wall time after the
previous one (a lockstep run faster than real time) is skipped
(``skipped_updates`` in the metrics) so the node keeps up with the blocks,
unless no newer block follows (end of a run): then it is published late, on a
wall-clock timer. Blocks lost anyway are counted in ``dropped_blocks``
(status WARN); a block that comes twice, or after its seq was processed, is
counted in ``ignored_blocks``. In real time, a measured input that stays
missing for ``STALE_AFTER_S`` while its partners wait is named on
``analysis/metrics`` (WARN, ``stale_inputs``) once per stall, and its return
is logged.
"""
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from gear_bench.node_support.common import (BenchNode, OK, WARN, NodeParameterError, ParamSpec, build_physics,
                                           declare_parameters, diagnostic_array, diagnostic_array_of,
                                           resolve_config_path, run_node)
from gear_bench.node_support.ros_io import BLOCK_QOS, DEFAULT_QOS, block_to_msg, msg_to_block
from gear_model.analysis.condition_indicators import SIGNAL_SHAFTS
from gear_model.analysis.signals import dte_from_encoders
from gear_model.analysis.streaming import StreamingAnalyzer
from gear_model.physics.geometry import GearGeometry
from gear_model.physics.parameters import ParameterError, load_parameters

PARAMETERS = (
    ParamSpec('gear_pair', 'config/gear_pair.yaml', 'gear-pair YAML (base radii, tooth numbers)'),
    ParamSpec('window_s', 1.0, 'analysis window [s]', min_value=0.05, max_value=60.0),
    ParamSpec('publish_period_blocks', 25, 'measured blocks between metric updates [blocks] '
              '(25 x 10 ms = 4 Hz)', min_value=1, max_value=50),
    ParamSpec('encoder_counts_per_rev', 14400, 'encoder counts per revolution, x4 included [1/rev]',
              min_value=1, max_value=100_000_000),
    ParamSpec('max_mesh_harmonic', 4, 'DTE band edge: mesh harmonic [-]', min_value=1, max_value=40),
    ParamSpec('max_spectrum_frequency_hz', 3000.0, 'highest frequency published in the spectra [Hz]',
              min_value=10.0, max_value=25_000.0),
    ParamSpec('predictor_namespace', '', 'namespace of a gear_pair predictor ("" = none) [-]'),
    ParamSpec('prediction_delay_s', 0.05, 'the residual leaves out the newest this-many seconds, which '
              'the predictor may not have reached yet [s]', min_value=0.0, max_value=1.0),
    ParamSpec('indicator_period_blocks', 100, 'measured blocks between condition-indicator updates [blocks] '
              '(100 x 10 ms = 1 Hz)', min_value=1, max_value=6000),
    ParamSpec('min_update_interval_s', 0.1, 'skip a metric update that comes sooner than this after the '
              'previous one (lockstep faster than real time: keep up with the blocks) [s, wall clock]',
              min_value=0.0, max_value=10.0),
)

#: metrics also published as std_msgs/Float64 on analysis/<name>
PLOT_METRICS = ('dte_rms_m', 'max_dte_m', 'dte_mean_m', 'accel_rms_m_s2', 'mesh_frequency_hz',
                'latency_s', 'residual_rms_m', 'residual_mean_m')
#: condition indicators also published as std_msgs/Float64 on analysis/condition_indicators/<tsa>/<name>
PLOT_INDICATORS = ('fm0', 'fm4', 'na4', 'm6a', 'm8a', 'energy_ratio', 'sideband_level_factor', 'sideband_index')
#: unit suffix of the signal-valued indicators, per signal
_INDICATOR_SUFFIX = {'dte': ('m', 'm2'), 'accel': ('m_s2', 'm2_s4')}
#: blocks a lone encoder, accel or torque block waits for its partners [blocks]: in real time the
#: streams arrive within a few blocks of each other; in lockstep the plant does not wait for the
#: sensor nodes, so one may fall behind another by up to the QoS depth (1000) at full speed-up
_PAIR_WAIT_BLOCKS = {'real_time': 150, 'lockstep': 900}
#: real time: a measured block whose partners have not come after this long [s, wall clock] makes the
#: analyzer say which input is stale (status WARN on analysis/metrics) while it keeps waiting
STALE_AFTER_S = 0.25
#: topic of each paired stream, for messages
_STREAM_TOPICS = {'enc': 'daq/encoders', 'acc': 'daq/accel', 'torque': 'daq/torque', 'pred': 'predicted'}
#: measured streams processed together, block by block in seq order
_PAIRED = ('enc', 'acc', 'torque')


#: below this pinion speed [rpm] the shafts are taken as standing (no mesh-order metrics)
STANDING_RPM = 0.5


def _level(metrics):
    """(level, message) of an update: turning forward or standing (OK), turning backward, or, at a steady
    speed (the window's two halves within the tolerance), an accelerometer peak that is not the mesh
    frequency the encoders give (WARN)."""
    f1 = metrics['pinion_frequency_hz']
    if math.isnan(f1) or abs(f1) * 60.0 < STANDING_RPM:
        return OK, 'shafts not turning: no mesh-order metrics'        # a bench at rest: a state, no alarm
    if f1 < 0:
        return WARN, 'pinion turning backward (%.2f rpm): mesh-order metrics need forward rotation' % (60.0 * f1)
    mismatch, tolerance = metrics['mesh_frequency_mismatch_pct'], metrics['mesh_frequency_tolerance_pct']
    steady = abs(metrics.get('speed_change_pct', 0.0)) <= tolerance       # NaN: not measured, not steady
    if not math.isnan(mismatch) and abs(mismatch) > tolerance and steady:
        return WARN, ('accelerometer peak at %.1f Hz is %+.1f %% off the encoders\' mesh frequency %.1f Hz '
                      '(tolerance %.1f %%): it is another line (a resonance or a sideband), not the mesh' % (
                          metrics['mesh_frequency_hz'], mismatch, metrics['mesh_frequency_from_encoder_hz'],
                          tolerance))
    return OK, 'ok'


class AnalyzerNode(BenchNode):
    """Live analysis of the measured bench topics (encoder, accel and torque blocks paired by seq)."""

    def __init__(self):
        super().__init__('analyzer')
        self.params = p = declare_parameters(self, PARAMETERS)
        geo = build_physics(self, lambda path: GearGeometry.from_parameters(load_parameters(path)),
                            resolve_config_path('analyzer', 'gear_pair', p.gear_pair))
        if p.prediction_delay_s >= p.window_s:
            raise NodeParameterError('analyzer', 'prediction_delay_s', p.prediction_delay_s,
                                     'shorter than window_s = %g s' % p.window_s)
        if p.predictor_namespace and not p.predictor_namespace.startswith('/'):
            raise NodeParameterError('analyzer', 'predictor_namespace', p.predictor_namespace,
                                     'an absolute namespace such as /predictor, or "" for none')
        self.geometry = geo
        # with a predictor its block of each seq is paired too, so that the residual of an update
        # uses the same predictions at any lockstep speed-up
        self.paired = _PAIRED + (('pred',) if p.predictor_namespace else ())
        self.missing_predictions = 0
        self.pair_wait_blocks = _PAIR_WAIT_BLOCKS[
            'lockstep' if self.get_parameter('use_sim_time').value else 'real_time']
        self.analyzer = None          # built at the first block (its sample rate)
        self.pending = {}             # seq -> {'enc': Block, 'acc': Block}
        self.pending_since = {}       # seq -> wall time [s, monotonic] its first block came
        self.stale_inputs = None      # topics named in the last stale-input warning (None: all came)
        self.real_time = not self.get_parameter('use_sim_time').value
        self.processed_seq = -1
        self.dropped_blocks = 0
        self.ignored_blocks = 0       # a block for a seq already processed, or twice: not used
        self.skipped_updates = 0
        self.indicator_cpu_s = 0.0    # thread CPU time spent on condition-indicator updates [s]
        self.indicator_bench_s = 0.0  # bench time those updates covered [s]
        self.last_update_wall_s = -math.inf
        self.deferred_seq = None      # a skipped update, published if no newer block follows
        self.dte_seq = 0              # seq of analysis/dte: counts the blocks of that topic
        self.torque = {}
        self.metric_pubs = {k: self.create_publisher(Float64, 'analysis/' + k, DEFAULT_QOS) for k in PLOT_METRICS}
        self.metrics_pub = self.create_publisher(DiagnosticArray, 'analysis/metrics', DEFAULT_QOS)
        self.indicators_pub = self.create_publisher(DiagnosticArray, 'analysis/condition_indicators', DEFAULT_QOS)
        self.indicator_pubs = {
            (tsa, name): self.create_publisher(Float64, 'analysis/condition_indicators/%s/%s' % (tsa, name),
                                               DEFAULT_QOS)
            for tsa in ('%s_%s' % ss for ss in SIGNAL_SHAFTS) for name in PLOT_INDICATORS}
        self.dte_pub = self.create_publisher(Float64MultiArray, 'analysis/dte', BLOCK_QOS)
        self.spectrum_pubs = {k: self.create_publisher(Float64MultiArray, 'analysis/%s_spectrum' % k, DEFAULT_QOS)
                              for k in ('dte', 'accel')}
        self.create_subscription(Float64MultiArray, 'daq/encoders', self._on_encoders, BLOCK_QOS)
        self.create_subscription(Float64MultiArray, 'daq/accel', self._on_accel, BLOCK_QOS)
        self.create_subscription(Float64MultiArray, 'daq/torque', self._on_torque, BLOCK_QOS)
        if p.predictor_namespace:
            self.create_subscription(Float64MultiArray, p.predictor_namespace.rstrip('/') + '/predicted',
                                     self._on_predicted, BLOCK_QOS)
        # wall-clock timer: the stream may stop (end of a lockstep run) right after a skipped update
        self.create_timer(min(p.min_update_interval_s or 0.1, 0.1), self._on_timer,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info('analyzing %s/daq/* (window %.2f s, every %d blocks)%s' % (
            self.get_namespace(), p.window_s, p.publish_period_blocks,
            ', residuals vs %s/predicted' % p.predictor_namespace if p.predictor_namespace else ''))

    def _ensure_analyzer(self, block):
        if self.analyzer is None:
            g, p = self.geometry, self.params
            self.analyzer = build_physics(self, StreamingAnalyzer, g.rb1, g.rb2, g.z1, g.z2, block.fs_hz,
                                          p.window_s, p.encoder_counts_per_rev, p.max_mesh_harmonic,
                                          p.prediction_delay_s)

    def _on_encoders(self, msg):
        block = msg_to_block(msg)
        dte = dte_from_encoders(block.channel('pinion_angle'), block.channel('wheel_angle'),
                                self.geometry.rb1, self.geometry.rb2, self.params.encoder_counts_per_rev)
        self.dte_pub.publish(block_to_msg(block.t0_ns, block.fs_hz, self.dte_seq, ('dte[m]',), dte[:, None]))
        self.dte_seq += 1
        self._pair(block, 'enc')

    def _on_accel(self, msg):
        self._pair(msg_to_block(msg), 'acc')

    def _on_torque(self, msg):
        self._pair(msg_to_block(msg), 'torque')

    def _on_predicted(self, msg):
        self._pair(msg_to_block(msg), 'pred')

    def _pair(self, block, kind):
        """Process blocks in seq order once every stream of _PAIRED has them (drop lone ones after a while)."""
        self._ensure_analyzer(block)
        if block.seq <= self.processed_seq or kind in self.pending.get(block.seq, {}):
            self.ignored_blocks += 1      # a duplicate, or later than the pairing wait
            return
        self.pending.setdefault(block.seq, {})[kind] = block
        self.pending_since.setdefault(block.seq, time.monotonic())
        while self.pending:
            seq = min(self.pending)
            pair = self.pending[seq]
            complete = len(pair) == len(self.paired)
            if not complete and max(self.pending) - seq < self.pair_wait_blocks:
                return
            del self.pending[seq]
            self.pending_since.pop(seq, None)
            if self.processed_seq >= 0 and seq != self.processed_seq + 1:
                self.dropped_blocks += seq - self.processed_seq - 1
            if complete and self.stale_inputs:
                self.get_logger().info('%s came again at seq %d' % (', '.join(self.stale_inputs), seq))
                self.stale_inputs = None
            if any(kind not in pair for kind in _PAIRED):
                self.dropped_blocks += 1
            elif not complete:
                self.missing_predictions += 1     # the measured blocks are there, the prediction is not
            self.processed_seq = seq
            if 'pred' in pair:
                b = pair['pred']
                self.analyzer.push_prediction(b.t0_ns, b.channel('dte'), b.channel('pinion_angle'),
                                              b.channel('wheel_angle'))
            if 'enc' in pair:
                b = pair['enc']
                self.analyzer.push_encoders(b.t0_ns, b.channel('pinion_angle'), b.channel('wheel_angle'))
            if 'acc' in pair:
                self.analyzer.push_accel(pair['acc'].t0_ns, pair['acc'].channel('accel_loa'))
            if 'torque' in pair:     # the operating point of the newest block, whatever the arrival order
                b = pair['torque']
                self.torque = {'input_torque_nm': float(b.channel('input_torque').mean()),
                               'output_torque_nm': float(b.channel('output_torque').mean()),
                               'pinion_speed_rpm': float(b.channel('input_speed').mean())}
            if seq % self.params.indicator_period_blocks == self.params.indicator_period_blocks - 1:
                b = pair.get('enc') or pair.get('acc')
                self._publish_indicators(b.n_samples / b.fs_hz if b is not None else 0.0)
            if seq % self.params.publish_period_blocks == self.params.publish_period_blocks - 1:
                now_s = time.monotonic()
                if now_s - self.last_update_wall_s < self.params.min_update_interval_s:
                    self.skipped_updates += 1     # blocks come faster than real time: keep up with them
                    self.deferred_seq = seq
                else:
                    self.last_update_wall_s = now_s
                    self.deferred_seq = None
                    self._publish()

    def _on_timer(self):
        self._report_stale()
        self._publish_deferred()

    def _report_stale(self):
        """Real time: say which measured input has not come for the oldest waiting block."""
        if not self.real_time or not self.pending:
            return
        seq = min(self.pending)
        waited_s = time.monotonic() - self.pending_since[seq]
        missing = tuple(_STREAM_TOPICS[k] for k in self.paired if k not in self.pending[seq])
        if waited_s < STALE_AFTER_S or not missing or self.stale_inputs == missing:
            return
        self.stale_inputs = missing
        text = 'stale input: no %s block for seq %d for %.2f s (waiting up to %d blocks, then dropped)' % (
            ', '.join(missing), seq, waited_s, self.pair_wait_blocks)
        self.get_logger().warning(text)
        values = {'stale_inputs': ','.join(missing), 'stale_for_s': round(waited_s, 3), 'waiting_seq': seq,
                  'dropped_blocks': self.dropped_blocks, 'ignored_blocks': self.ignored_blocks}
        self.metrics_pub.publish(diagnostic_array(self.get_clock().now().nanoseconds,
                                                  self.get_fully_qualified_name(), 'analyzer', WARN, text, values))

    def _publish_deferred(self):
        """Publish a skipped update whose window is still the newest (no block came after it)."""
        if (self.deferred_seq is not None and self.deferred_seq == self.processed_seq
                and time.monotonic() - self.last_update_wall_s >= self.params.min_update_interval_s):
            self.skipped_updates -= 1
            self.deferred_seq = None
            self.last_update_wall_s = time.monotonic()
            self._publish()

    def _publish_indicators(self, block_s):
        """The condition indicators of the window (nothing until it holds a revolution of each shaft);
        their CPU time is counted against the ``block_s`` [s] of bench time between updates."""
        start = time.thread_time()
        try:
            self._compute_and_publish_indicators()
        finally:
            self.indicator_cpu_s += time.thread_time() - start
            self.indicator_bench_s += self.params.indicator_period_blocks * block_s

    def _compute_and_publish_indicators(self):
        try:
            indicators = self.analyzer.condition_indicators()
        except ParameterError as exc:
            self.get_logger().warning('no condition indicators: %s' % exc)
            return
        if not indicators:
            return
        statuses = []
        for tsa, ind in indicators.items():
            signal, shaft = tsa.split('_')
            unit, unit2 = _INDICATOR_SUFFIX[signal]
            values = {k: v for k, v in ind.as_dict().items() if k not in ('sideband_index', 'residual_variance')}
            values['sideband_index_' + unit] = ind.sideband_index
            values['residual_variance_' + unit2] = ind.residual_variance
            statuses.append(('%s/%s' % (self.get_fully_qualified_name(), tsa), 'analyzer', OK,
                             '%s TSA on the %s' % ('DTE' if signal == 'dte' else 'acceleration', shaft), values))
            for name in PLOT_INDICATORS:
                self.indicator_pubs[tsa, name].publish(Float64(data=float(getattr(ind, name))))
        self.indicators_pub.publish(diagnostic_array_of(self.analyzer.newest_sample_ns, statuses))

    def _publish(self):
        newest = self.analyzer.newest_sample_ns
        try:
            metrics = self.analyzer.metrics()
            spectra = self.analyzer.spectra(self.params.max_spectrum_frequency_hz)
        except ParameterError as exc:    # data the analysis cannot use (e.g. a shaft turning backward)
            self.metrics_pub.publish(diagnostic_array(newest, self.get_fully_qualified_name(), 'analyzer',
                                                      WARN, 'no metrics: %s' % exc, {}))
            return
        now_ns = self.get_clock().now().nanoseconds
        metrics['latency_s'] = (now_ns - newest) * 1e-9
        metrics['newest_sample_ns'] = newest
        metrics['dropped_blocks'] = self.dropped_blocks
        metrics['ignored_blocks'] = self.ignored_blocks
        metrics['indicators_cpu_percent_of_core'] = (100.0 * self.indicator_cpu_s / self.indicator_bench_s
                                                     if self.indicator_bench_s > 0 else float('nan'))
        if self.params.predictor_namespace:
            metrics['missing_predictions'] = self.missing_predictions
        metrics['skipped_updates'] = self.skipped_updates
        metrics.update(self.torque)
        level, text = _level(metrics)
        if self.dropped_blocks:
            level, text = WARN, '%d measured blocks dropped (windows restart at gaps)' % self.dropped_blocks
        self.metrics_pub.publish(diagnostic_array(newest, self.get_fully_qualified_name(), 'analyzer',
                                                  level, text, metrics))
        for key, pub in self.metric_pubs.items():
            pub.publish(Float64(data=float(metrics[key])))
        fm = metrics['mesh_frequency_from_encoder_hz']
        units = {'dte': 'm', 'accel': 'm/s^2'}
        for key, (freq, amp) in spectra.items():
            msg = Float64MultiArray()
            df = float(freq[1] - freq[0]) if freq.size > 1 else 0.0
            msg.layout.dim = [
                MultiArrayDimension(label='frequency|f0_hz=0|df_hz=%r|mesh_frequency_hz=%r' % (df, fm),
                                    size=freq.size, stride=freq.size),
                MultiArrayDimension(label='channel|amplitude[%s]' % units[key], size=1, stride=1)]
            msg.data = amp.tolist()
            self.spectrum_pubs[key].publish(msg)


def main(args=None):
    return run_node(AnalyzerNode, args)


if __name__ == '__main__':
    sys.exit(main())
